#!/usr/bin/env bash
# Regenerates README.md's `sailtow paper` block (between the readme-paper
# markers) from a real run: the summary table and the count line, with the
# wall time the run took.
# Usage: scripts/readme-paper.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin sailtow
out=target/readme
mkdir -p "$out"
start=$(date +%s.%N)
target/release/sailtow paper > "$out/paper.txt"
end=$(date +%s.%N)
python3 - "$out/paper.txt" "$start" "$end" <<'PYEOF'
import re, sys
path, start, end = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
lines = open(path).read().rstrip("\n").split("\n")
# The table: from the header to the first blank line after it; then the count line.
head = next(i for i, l in enumerate(lines) if l.startswith("#   id"))
stop = next(i for i in range(head, len(lines)) if lines[i] == "")
table = "\n".join(lines[head:stop] + ["", lines[-1]])
body = f"`sailtow paper` ({end - start:.1f} s wall), its table and its last line:\n\n```text\n{table}\n```"
text = open("README.md").read()
assert "<!-- readme-paper:begin -->" in text and "<!-- readme-paper:end -->" in text, "README.md has no readme-paper markers"
text = re.sub(r"(<!-- readme-paper:begin -->\n).*?(<!-- readme-paper:end -->)", lambda m: m.group(1) + body + "\n" + m.group(2), text, flags=re.S)
open("README.md", "w").write(text)
PYEOF
echo "README.md's paper block regenerated from $out/paper.txt"
