"""Write or check generated/: the entry point behind `anglestate generate`."""

import time
from pathlib import Path

from .codegen import stale_diff, write_files
from .derivation import generate

GENERATED_ROOT = Path(__file__).resolve().parent.parent / "generated"


def run(root=GENERATED_ROOT, check=False):
    """Regenerate into root, or with check=True compare only.

    Returns (stale diff or '', number of files, seconds taken).
    """
    start = time.perf_counter()
    files = generate()
    diff = stale_diff(files, root)
    if not check and diff:
        write_files(files, root)
    return diff, len(files), time.perf_counter() - start


def main(argv=None):
    """`python -m anglestate.derive.generate [--check]`: works even when generated/ is
    missing or broken, where the `anglestate` command (which imports it) cannot start."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="python -m anglestate.derive.generate")
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    diff, count, seconds = run(check=args.check)
    if args.check and diff:
        sys.stdout.write(diff)
        print("generated/ is stale; regenerate with: anglestate generate", file=sys.stderr)
        return 1
    print(f"{GENERATED_ROOT}: {count} files ({seconds:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
