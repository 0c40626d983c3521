"""``twin report``: the paper-layout figures are written as PNG files."""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib")

from twin.viz.report import write_report

EXPECTED = [
    "fig03_sim_error_smc",
    "fig04_sim_error_comparison",
    "fig05_sim_torque_comparison",
    "fig09_step_response",
    "fig10_phase_portrait",
    "fig11_exp_error_smc",
    "fig12_exp_torque_smc",
    "fig13_exp_error_comparison",
    "fig14_exp_torque_comparison",
    "fig15_payload_error_smc",
    "fig16_payload_error_change",
]


def test_report_writes_every_figure(reproduced, tmp_path):
    paths = write_report(reproduced.runs, tmp_path / "figs")
    assert [p.stem for p in paths] == EXPECTED
    for p in paths:
        head = p.read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000, p
