// Generates src/gen/facerelay_pb.js from proto/facerelay.proto with Debian's protoc and
// npm's protoc-gen-es (the generated code is a build product, never committed).
import { execFileSync } from "node:child_process";
import { mkdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const root = join(dirname(fileURLToPath(import.meta.url)), "..");
const protoDir = join(root, "..", "..", "proto");
const out = join(root, "src", "gen");
mkdirSync(out, { recursive: true });
const plugin = join(root, "node_modules", ".bin", "protoc-gen-es");
try {
  execFileSync(
    "protoc",
    [
      `--plugin=protoc-gen-es=${plugin}`,
      `--es_out=${out}`,
      "--es_opt=target=js+dts,import_extension=js",
      `-I${protoDir}`,
      join(protoDir, "facerelay.proto"),
    ],
    { stdio: "inherit" },
  );
} catch (error) {
  console.error(`generate: protoc failed on ${join(protoDir, "facerelay.proto")} (is Debian's protobuf-compiler installed, and npm ci run?)`);
  process.exit(1);
}
