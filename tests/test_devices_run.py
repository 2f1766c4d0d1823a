"""A run over several devices: one ordinary run per device, a device list, and one report with
the build and trace tables of both side by side (PoCL twice where Intel is not installed)."""

import json

import pytest

from harness.cl import alias_of, device_list
from harness.errors import GridbenchError
from harness.experiments.runner import device_specs

CONFIG = """
[run]
name = "two"
device = "{devices}"
repeats = 1
frames = 1
cpu_reference = true

[render]
size = 32
layouts = ["compressed", "rank"]

[[scenes]]
name = "fairy_forest"
scale = 0.01

[experiments]
table1 = true
table2 = true
figure1 = false
figure3 = false
figure4 = false
figure5 = true

[figure5]
scene = "fairy_forest"
scales = [0.01, 0.012]
repeats = 1
"""


def test_device_specs():
    assert device_specs("") == [""] and device_specs(" intel ") == ["intel"]
    assert device_specs("pocl, intel") == ["pocl", "intel"]
    with pytest.raises(GridbenchError, match="empty device name"):
        device_specs("pocl,,intel")


@pytest.mark.slow  # about 75 s on 2 busy cores: a run on each device, Embree peers, two reports
def test_two_devices_give_one_report_with_both(tmp_path):
    from harness.config import load_config
    from harness.experiments.runner import run_config
    from harness.report.devices import build_multi_report

    second = "intel" if any(alias_of(d.platform) == "intel" for _, d in device_list()) else "pocl"
    cfg_path = tmp_path / "two.toml"
    cfg_path.write_text(CONFIG.format(devices=f"pocl, {second}"))
    group = run_config(load_config(cfg_path), root=tmp_path / "results", progress=False)
    entries = json.loads((group / "devices.json").read_text())["devices"]
    assert [e["spec"] for e in entries] == ["pocl", second]
    labels = [e["label"] for e in entries]
    assert labels[0] == "pocl" and labels[1] == ("intel" if second == "intel" else "pocl1")
    for e in entries:
        meta = json.loads((tmp_path / "results" / e["run"] / "meta.json").read_text())
        assert meta["testbed"]["cl_device_label"] == e["label"].rstrip("1")
    index = build_multi_report(group, tmp_path / "reports")
    html = index.read_text()
    for label in labels:
        assert f">{label}<" in html
    assert "compute_domain_bits" in html and "fill_offsets" in html  # the build stages
    assert "Mrays/s" in html and "compressed" in html and "rank" in html  # the trace table
    assert "Figure 5" in html
    for e in entries:  # each device's own report is linked and exists
        assert (tmp_path / "reports" / e["run"] / "index.html").is_file()
        assert f"../{e['run']}/index.html" in html
