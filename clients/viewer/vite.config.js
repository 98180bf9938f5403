import { defineConfig } from "vite";

export default defineConfig({
  base: "./",
  build: {
    outDir: "dist",
    emptyOutDir: true,
    chunkSizeWarningLimit: 1024,
    // two pages: the live view and the marker editor (src/editor/)
    rollupOptions: { input: { index: "index.html", editor: "editor.html" } },
  },
  test: { include: ["tests/unit/**/*.test.js"] },
});
