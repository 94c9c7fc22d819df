"""The score of the last mutmut run (.ci/mutation), per module, and its survivors.

Run in the folder mutmut ran in (.mutation/): reads mutants/**/*.meta (mutmut's own record
of each mutant's exit code) and prints, per module, the mutants killed (a test failed),
timed out (counted as detected, as mutmut does), survived (every test passed), suspicious
(mutmut's worker itself failed, exit 35: not counted as detected) and not covered (no
selected test calls the function, or not run yet), the score (killed + timed out) / (all but
skipped), and each survivor not listed as equivalent in .ci/mutation_equivalent.txt.

    python .ci/mutation_report.py [--fail-on-survivors PATTERN...]

With --fail-on-survivors, exit 1 when a mutant whose name matches a PATTERN (fnmatch, as
mutmut's own) survived, was not covered or was not run, and is not listed as equivalent.
"""

import fnmatch
import json
import pathlib
import sys
from collections import Counter, defaultdict

EQUIVALENT = pathlib.Path(__file__).resolve().parent / "mutation_equivalent.txt"
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", None: "not run"}
STATUS.update({code: "timeout" for code in (36, -24, 24, 152, 255)})


def equivalent():
    """{mutant name: why it is equivalent} from .ci/mutation_equivalent.txt ("name  # why")."""
    listed = {}
    for line in EQUIVALENT.read_text(encoding="utf-8").splitlines():
        name, _, why = line.partition("#")
        if name.strip():
            listed[name.strip()] = why.strip()
    return listed


def results(folder=pathlib.Path("mutants")):
    """{mutant name: status} of every mutant mutmut recorded."""
    found = {}
    for meta in sorted(folder.rglob("*.meta")):
        for name, code in json.loads(meta.read_text(encoding="utf-8"))["exit_code_by_key"].items():
            found[name] = STATUS.get(code, "suspicious")
    return found


def module_of(name):
    return name.split(".x", 1)[0].split(".xǁ", 1)[0]


def main(argv):
    patterns = argv[argv.index("--fail-on-survivors") + 1 :] if "--fail-on-survivors" in argv else None
    found, listed = results(), equivalent()
    if patterns is not None:
        found = {k: v for k, v in found.items() if any(fnmatch.fnmatch(k, p) for p in patterns)}
    if not found:
        print("mutation: no mutant recorded (run .ci/mutation first)", file=sys.stderr)
        return 1
    by_module = defaultdict(Counter)
    for name, status in found.items():
        by_module[module_of(name)][status] += 1
    total = Counter()
    print(
        f"{'module':48} {'mutants':>7} {'killed':>6} {'timeout':>7} {'survived':>8} {'suspect':>7} "
        f"{'no tests':>8} {'score':>6}"
    )
    for module in sorted(by_module):
        counts = by_module[module]
        total.update(counts)
        print(_line(module, counts))
    print(_line("all", total))
    open_survivors = [
        name for name, status in found.items() if status in ("survived", "no tests", "not run") and name not in listed
    ]
    equivalents = [name for name, status in found.items() if status == "survived" and name in listed]
    print(f"survivors listed as equivalent: {len(equivalents)}; not listed: {len(open_survivors)}")
    for name in open_survivors:
        print(f"  {found[name]}: {name}")
    return 1 if patterns is not None and open_survivors else 0


def _line(module, counts):
    counted = sum(counts.values()) - counts["skipped"]
    detected = counts["killed"] + counts["timeout"]
    score = detected / counted if counted else float("nan")
    return (
        f"{module:48} {counted:7d} {counts['killed']:6d} {counts['timeout']:7d} {counts['survived']:8d} "
        f"{counts['suspicious']:7d} {counts['no tests'] + counts['not run']:8d} {score:6.1%}"
    )


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
