"""Writes the paper's controller (pi_robust.paper_controller("pi"), sample time 1e-4 s) as C99 in
single precision for a Cortex-M4F: paper_ctrl.h and paper_ctrl.c next to this script (the files
main.c includes). Run again after changing the design; tests/test_export_c.py checks that the
committed files are what this script writes."""

from pathlib import Path

import pi_robust as pr

#: The sample time the exported step is discretized for [s] (a 10 kHz timer interrupt).
SAMPLE_TIME = 1e-4


def export(directory=Path(__file__).resolve().parent):
    return pr.paper_controller("pi").export_c(directory, SAMPLE_TIME, precision="float", prefix="paper_ctrl")


if __name__ == "__main__":
    for path in export():
        print(path)
