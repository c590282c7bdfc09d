#!/usr/bin/env python
"""Copy the finished experiment runs into docs/ and print the README's headline tables.

    python scripts/publish_experiments.py [--runs runs] [--dest docs] [--sigma 0.3]

Figures go to docs/figures/<run>.png, summaries and meta.json to
docs/results/<run>_{summary,ratios,meta}.*; the headline tables are printed
and written to docs/results/headline.md.
"""

import argparse
from pathlib import Path

from visfm_gtsam.experiments.publish import headline_markdown, publish


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", default="runs", help="folder holding the run folders")
    ap.add_argument("--dest", default="docs", help="documentation folder")
    ap.add_argument("--sigma", type=float, default=0.3, help="sigma_u (px) of the ratio table")
    args = ap.parse_args(argv)
    for p in publish(Path(args.runs), Path(args.dest)):
        print(f"copied {p}")
    text = headline_markdown(Path(args.runs), args.sigma)
    (Path(args.dest) / "results" / "headline.md").write_text(text + "\n")
    print()
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
