"""``spherofuse precompile``: compiles the kernels of runs and of the demo's post-processing, keeps no files."""

import tempfile

from spherofuse.cli import main
from spherofuse.commands import _compile_notice, precompile_scenarios
from spherofuse.simulation import Simulation


def test_precompile_scenarios_are_one_per_model_and_valid():
    scenarios = precompile_scenarios()
    assert sorted(scenarios) == ["fluid", "solid", "tissue"]
    for model, sc in scenarios.items():
        assert {m["model"] for m in sc.materials.values()} == {model}
        sim = Simulation(sc)          # builds: the scenario is one a run accepts
        assert sim.n > 0


def test_precompile_compiles_every_stage_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert main(["precompile"]) == 0
    err = capsys.readouterr().err
    for stage in ("solid model", "fluid model", "tissue model", "demo run", "surfaces (mesh)",
                  "morphology (analyze)", "rendering (render)"):
        assert f"  {stage} ... " in err, err
    assert err.strip().splitlines()[-1].startswith("done in ")
    assert list(tmp_path.iterdir()) == []          # its demo run folder went with the temporary folder
    # afterwards a run of each model finds its kernels cached (no "compiling" notice)
    for sc in precompile_scenarios().values():
        assert _compile_notice(sc) == ""


def test_a_stop_inside_a_kernel_ends_precompile_as_a_stop(monkeypatch, capsys):
    """SIGTERM caught inside Numba comes out as another error (SystemError): precompile still exits 143."""
    import signal

    from spherofuse import commands, interrupt

    def stopped_inside_a_kernel(scenario):
        interrupt.request(signal.SIGTERM)
        raise SystemError("CPUDispatcher(<function f>) returned a result with an exception set")

    monkeypatch.setattr(commands, "_warm_up", stopped_inside_a_kernel)
    assert main(["precompile", "--runs-only"]) == 143
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "spherofuse precompile: interrupted"
    assert "Traceback" not in err
