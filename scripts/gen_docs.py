"""Rewrite the generated blocks of README.md, docs/reproduction.md and docs/full-run/README.md
from docs/full-run/claims.json and meta.json (linkacq.figures.docs).

    python scripts/gen_docs.py            # rewrite
    python scripts/gen_docs.py --check    # exit 1 if a committed block is stale
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from linkacq.figures import docs  # noqa: E402


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if "--check" in argv:
        bad = docs.stale(root)
        for rel in bad:
            print(f"{rel}: generated blocks differ from {docs.RUN_DIR}/claims.json "
                  "(run python scripts/gen_docs.py)", file=sys.stderr)
        return 1 if bad else 0
    for rel in docs.update(root):
        print(f"rewrote {rel}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
