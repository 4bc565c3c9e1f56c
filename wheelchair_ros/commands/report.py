"""`wheelchair-ros report SOURCE --out DIR`: a self-contained HTML page of a result (issue 16)."""

from __future__ import annotations

import argparse
import sys

NAME = "report"
HELP = "write a self-contained HTML report (figures, tables, stroke animation) of a result"
DESCRIPTION = """\
Writes DIR/index.html: one page with its figures, tables, styles and the stroke animation's script
inline (no network, no fetch: it opens from disk), and stroke.gif beside it for slides. SOURCE is
  a `solve --json` result         the three-phase stroke: horizon angles, angular velocities and
                                  kinetic energy with the phase boundaries (Figures 9.5-9.9), the
                                  energy ledger, the pushrim impact (Table 9.1)
  an `inverse --json` result      the performed stroke's N-phase cost next to the model stroke's
                                  (Figures 9.10-9.11)
  an `analyze` output directory   2D vs 3D joint angles (Figure 5.5), energies (4.11-4.16,
                                  5.9-5.12), the clinical parameters per cycle, the evidence for gap
                                  filling, the filter cutoff and push detection
  a recorded bag                  topics, counts, QoS, /diagnostics drops, the live cycles (and
                                  their live cost with cycle_solutions), and the analysis re-run on
                                  its markers (into DIR/analysis)
  a `search --out` folder         counts by kind (a banner when partial), heatmaps (Table 9.2),
                                  trends (Figures 9.13-9.15), the Pareto front, the best strokes
                                  and the best stroke's animation
  a `calibrate --out` file        cluster fit residuals per frame and marker, probe-tip spreads,
                                  the landmarks in their cluster frames (no animation)
A solve or inverse result is solved again from the inputs its JSON names and must give its muscle
energy again. A SOURCE that is none of these, or one that is incomplete, is refused naming what is
missing, and no index.html is written.

Example:
  wheelchair-ros solve --params config/piston_cycle_1.yaml --json > stroke.json
  wheelchair-ros report stroke.json --out out/report_stroke
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", metavar="SOURCE", help="a solve/inverse --json file, an analyze output directory, "
                                                         "a bag, a search --out folder or a calibration file")
    parser.add_argument("--out", required=True, metavar="DIR", help="directory for index.html (and stroke.gif)")
    parser.add_argument("--markers", metavar="FILE", help="for a bag: the marker set its markers are analysed with "
                                                          "(default config/markers_thesis.yaml)")


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.report import write_report

    kind, page = write_report(args.source, args.out, markers=args.markers)
    print(f"report ({kind}) written: open {page.resolve().as_uri()}", file=sys.stderr)
    print(page)
    return 0
