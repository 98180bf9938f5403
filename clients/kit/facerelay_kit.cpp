int main() { return 0; }  // placeholder: facerelay-kit in progress
