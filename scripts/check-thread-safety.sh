#!/usr/bin/env bash
# Clang's thread-safety analysis over adit's product sources (CI, .ci/run): every translation
# unit of core/, frontend/, backend/, proto/, server/, client/ and sim/ listed in
# BUILD_DIR/compile_commands.json (a g++ build's: its proto-generated headers must exist, i.e.
# after that build) is parsed by Debian's clang 14 with -fsyntax-only -Wthread-safety
# -Werror=thread-safety: an access to an ABSL_GUARDED_BY field without its mutex, a call
# without a required lock, a lock held twice or not released fails the check. No object is
# built (about a tenth of a build's time). The build's own warning flags are left out (the g++
# build checks those), as are the flags clang does not take. Tests, benches and fuzzers are not
# checked. Installs clang-14 (Debian 12) when missing (scripts/install-deps.sh).
#   usage: scripts/check-thread-safety.sh BUILD_DIR [SOURCE...]   (SOURCE: only these files)
set -euo pipefail
build=${1:?usage: scripts/check-thread-safety.sh BUILD_DIR}
db="$build/compile_commands.json"
if [ ! -f "$db" ]; then
  echo "check-thread-safety: $db is missing: build first (./quickstart build)" >&2
  exit 2
fi
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/install-deps.sh" clang-14 python3
exec python3 - "$db" "$root" "$(nproc)" "${@:2}" <<'PYTHON'
import concurrent.futures, json, os, shlex, subprocess, sys, time

db, root, jobs = sys.argv[1], os.path.realpath(sys.argv[2]), int(sys.argv[3])
only = {os.path.normpath(f) for f in sys.argv[4:]}
PRODUCT = ("core", "frontend", "backend", "proto", "server", "client", "sim")
CHECK = ["-fsyntax-only", "-Wthread-safety", "-Werror=thread-safety"]
# g++ flags clang 14 rejects (none today; add them here when the build grows one).
GCC_ONLY_PREFIXES = ("-fconcepts-diagnostics-depth", "-fno-semantic-interposition")

def args_of(entry):
    argv = entry["arguments"] if "arguments" in entry else shlex.split(entry["command"])
    out, skip = ["clang++-14"], False
    for a in argv[1:]:
        if skip:
            skip = False
        elif a == "-o":
            skip = True
        elif a == "-c" or a == entry["file"] or a.startswith(("-O", "-W", "-w")):
            pass  # no object, no optimiser, the build's warnings are g++'s business
        elif a.startswith(GCC_ONLY_PREFIXES):
            pass
        else:
            out.append(a)
    return out + CHECK + [entry["file"]]

entries = []
for e in json.load(open(db)):
    path = os.path.realpath(os.path.join(e["directory"], e["file"]))
    rel = os.path.relpath(path, root)
    if rel.split(os.sep)[0] in PRODUCT and (not only or rel in only):
        entries.append((rel, e))
entries.sort()
if not entries:
    sys.exit(f"check-thread-safety: no product sources of {root} in {db}")

def check(item):
    rel, e = item
    r = subprocess.run(args_of(e), cwd=e["directory"], capture_output=True, text=True)
    return rel, r.returncode, r.stdout + r.stderr

start = time.time()
failed = 0
with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
    for rel, code, output in pool.map(check, entries):
        if code != 0 or "warning:" in output:
            failed += 1
            sys.stdout.write(f"check-thread-safety: {rel}:\n{output}")
print(f"check-thread-safety: {len(entries)} files, {failed} with diagnostics, "
      f"{time.time() - start:.0f} s")
sys.exit(1 if failed else 0)
PYTHON
