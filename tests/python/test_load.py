"""bench/load.py, short: 8 clients (every role once: step, act on environments and on a session,
watch, metrics, and the limits probe) for 6 seconds against a server of BIN_DIR with a training
run in the background, held to the same conditions as the 60-second run (docs/testing.md, "Load
and crash trials"): no error but the probe's deliberate RESOURCE_EXHAUSTED, the server's threads
within the executor's workers plus the stated allowance, its RSS at the end within 10% of its RSS
halfway. The conditions are the script's own code (load.run_load), not a copy.

The 60-second run with 64 clients found what this short one cannot: each WatchRun from the start
copied the run's whole event log at once, so the server's RSS grew with the run's age times the
watchers (+17% between 30 s and 60 s; +19% with 32 watchers alone). Streams now copy it in slices,
which RunTest.EventsComeInSlicesOfTheAskedSize holds."""
import load
from conftest import BIN_DIR


def test_a_short_load_keeps_errors_threads_and_memory_within_the_bounds():
    report = load.run_load(BIN_DIR, clients=8, duration=6.0)
    load.print_report(report)
    assert not report["failures"], report["failures"]
    assert {"StepEnvironments", "ResetEnvironments", "Act", "CloseSession",
            "WatchRun/from_start", "GetMetrics", "GetRun", "Evaluate"} <= set(report["rpcs"]), (
                report["rpcs"])
    # The probe's over-the-limit CreateEnvironments are refused, and counted as deliberate.
    assert report["deliberate_resource_exhausted"].get("CreateEnvironments", 0) >= 1, report
    assert report["errors"] == 0
    assert report["threads"]["peak"] <= report["threads"]["bound"]
