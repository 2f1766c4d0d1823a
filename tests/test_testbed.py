"""The testbed record: what names the machine, and which of it decides whether timings compare."""

from harness import testbed


def test_testbed_names_the_machine(device):
    tb = testbed.testbed(device)
    for key in ("cpu", "cpu_cores", "cl_platform", "cl_device", "cl_driver_version", "version_pyopencl", "git_commit"):
        assert key in tb
    assert "PoCL" in tb["cl_platform_version"] or tb["cl_platform_version"]
    assert testbed.testbed_key(tb) == testbed.testbed_key(dict(tb, host="elsewhere"))
    assert testbed.testbed_key(tb) != testbed.testbed_key(dict(tb, cl_device="another GPU"))
