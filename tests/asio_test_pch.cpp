// Compiles tests/asio_test_pch.h once for the tests that reuse it.
