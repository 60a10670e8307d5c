"""The ``bcicore`` command: help with the core install alone, missing extras named, ``run``
taking its frequencies and channels from the calibration recording, ``run`` ending with
its stream."""

from __future__ import annotations

import queue
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

from bcicore.cli import MissingExtraError, build_detector, build_parser, main, require_extra
from bcicore.errors import ValidationError
from bcicore.replay import load_recording

# a child interpreter in which the optional extras are not installed: a module set to None
# in sys.modules is what importlib reports as absent (find_spec -> None, import fails)
_WITHOUT_EXTRAS = textwrap.dedent("""
    import sys
    for name in ("mne_lsl", "aiohttp", "mne_bids", "pybv"):
        sys.modules[name] = None
    from bcicore.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def _bcicore_without_extras(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _WITHOUT_EXTRAS, *argv],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("argv", [["--help"], ["replay", "--help"], ["run", "--help"],
                                  ["app", "--help"], ["calibrate", "--help"],
                                  ["session", "--help"], ["virtual-subject", "--help"],
                                  ["bids", "--help"]])
def test_help_works_without_any_extra(argv):
    out = _bcicore_without_extras(*argv)
    assert out.returncode == 0, out.stderr
    assert "usage: bcicore" in out.stdout
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("argv, extra", [
    (["replay", "synthetic"], "lsl"),
    (["run", "--detector", "ssvep-tdcca", "--stream", "nowhere"], "lsl"),
    (["app"], "app"),
    (["calibrate", "--out", "nowhere"], "app"),
    (["session", "--decoder", "d", "--out", "o", "--store", "s"], "app"),
    (["virtual-subject", "--url", "http://127.0.0.1:1/?token=x"], "app"),
    (["bids", "nowhere", "--root", "r", "--subject", "01"], "bids"),
])
def test_a_missing_extra_is_named_without_a_traceback(argv, extra):
    out = _bcicore_without_extras(*argv)
    assert out.returncode == 3, (out.stdout, out.stderr)
    assert f"pip install 'bcicore[{extra}]'" in out.stderr
    assert "Traceback" not in out.stderr


def test_require_extra_names_the_command_and_the_extra():
    require_extra("run", "lsl", "numpy")  # present: nothing happens
    with pytest.raises(MissingExtraError, match=r"bcicore x needs the 'y' extra"):
        require_extra("x", "y", "numpy", "surely_not_a_module_of_anyone")


def test_every_option_of_every_subcommand_has_a_help_text():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        for action in p._actions:
            assert action.help, f"bcicore {name} {action.option_strings}: no help text"


def test_run_takes_the_frequencies_of_its_calibration_recording():
    det = build_detector("ssvep-tdcca", 256.0, calibrate="synthetic-ssvep")
    rec = load_recording("synthetic-ssvep")
    from bcicore.io.datasets import EXO_EVENT_FREQS

    held = sorted({EXO_EVENT_FREQS[c] for c in rec.codes} - {0.0})
    assert tuple(det.freqs) == tuple(held)
    # an explicit choice still wins (here: another tile order) ...
    det = build_detector("ssvep-tdcca", 256.0, freqs=held[::-1], calibrate="synthetic-ssvep")
    assert tuple(det.freqs) == tuple(held[::-1])
    # ... and one the recording does not hold is refused, naming both
    with pytest.raises(ValidationError, match=r"one of \[12.0, 15.0, 20.0\]"):
        build_detector("ssvep-tdcca", 256.0, freqs=[12.0, 15.0, 20.0],
                       calibrate="synthetic-ssvep")


def test_run_finds_the_calibration_channels_by_name_in_the_stream():
    rec = load_recording("synthetic-ssvep")
    names = list(rec.raw.ch_names)
    stream = ["EOG", *reversed(names), "Trigger"]  # more channels, another order
    det = build_detector("ssvep-tdcca", 256.0, calibrate="synthetic-ssvep",
                         ch_names=stream)
    assert [stream[i] for i in det.channels] == names
    # decisions on the stream's layout equal those of the recording's own layout
    same = build_detector("ssvep-tdcca", 256.0, calibrate="synthetic-ssvep",
                          ch_names=names)
    data = rec.raw.get_data()[:, : 256 * 8]
    # the stream's other channels carry signals of their own, never read
    live = np.random.default_rng(0).normal(0.0, 1e-4, (len(stream), data.shape[1]))
    live[[stream.index(n) for n in names]] = data
    a = [d.label for d in det.update(live)]
    b = [d.label for d in same.update(data)]
    assert a == b and len(a) > 0
    with pytest.raises(ValidationError, match="missing"):
        build_detector("ssvep-tdcca", 256.0, calibrate="synthetic-ssvep",
                       ch_names=["EOG", *names[1:]])


def test_run_ends_when_its_stream_ends_for_good(tmp_path):
    pytest.importorskip("mne_lsl", reason="the lsl extra (mne-lsl) is not installed")
    from bcicore.replay import Replay

    name = f"cli-end-{np.random.default_rng().integers(1 << 30)}"
    # the EEG is served until the run decides on it (a run that starts slowly on a busy
    # machine must find the stream), then the sender goes away: the run must end by
    # itself, 2 s after its stall
    run = subprocess.Popen([sys.executable, "-m", "bcicore.cli", "run", "--detector",
                            "ssvep-welch", "--stream", name, "--timeout", "600",
                            "--end-timeout", "2", "--json", str(tmp_path / "run.json")],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    err: list[str] = []
    readers = [threading.Thread(target=lambda: [lines.put(x) for x in run.stdout]),
               threading.Thread(target=lambda: err.append(run.stderr.read()))]
    for r in readers:
        r.start()
    out: list[str] = []
    try:
        with Replay(load_recording("synthetic-ssvep"), name=name, n_repeat=1000):
            while run.poll() is None and not any(x.startswith("t=") for x in out):
                try:
                    out.append(lines.get(timeout=1.0))
                except queue.Empty:
                    continue
        run.wait(timeout=600)  # ends after the replay is gone
    finally:
        if run.poll() is None:
            run.kill()
        run.wait()
        for r in readers:
            r.join()
    while not lines.empty():
        out.append(lines.get())
    text, errors = "".join(out), "".join(err)
    assert run.returncode == 0, errors
    assert any(x.startswith("t=") for x in out), text  # it decided while the EEG flowed
    assert "stream ended" in text
    summary = __import__("json").loads((tmp_path / "run.json").read_text())
    assert summary["n_decisions"] > 0
    # library chatter stays out of the output without -v
    for noise in ("liblsl", "End of file", "Traceback"):
        assert noise not in text + errors


def test_main_returns_2_with_the_message_on_a_bcicore_error(capsys):
    pytest.importorskip("mne_lsl", reason="the lsl extra (mne-lsl) is not installed")
    assert main(["replay", "no/such/file.fif"]) == 2
    assert "does not exist" in capsys.readouterr().err
