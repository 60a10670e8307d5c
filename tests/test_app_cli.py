"""`bcicore app`: the subcommand hook, the served address, plants, the feed loop."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import signal
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from bcicore.app.cli import add_app_parser, build_parser, make_plant, run_app
from bcicore.app.drive import feed
from bcicore.app.plant_factory import parse_plant_params
from bcicore.errors import ValidationError
from bcicore.protocols import Decision

SRC = str(Path(__file__).resolve().parent.parent / "src")
_ENV = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
needs_aiohttp = pytest.mark.skipif(
    importlib.util.find_spec("aiohttp") is None,
    reason="serving the page needs the app extra (aiohttp)")

# a Python without aiohttp: the import fails as it does without the extra
_NO_AIOHTTP = "import sys; sys.modules['aiohttp'] = None; "


def test_the_subcommand_plugs_into_a_bcicore_parser():
    parser = argparse.ArgumentParser(prog="bcicore")
    sub = parser.add_subparsers(dest="command", required=True)
    add_app_parser(sub)
    args = parser.parse_args(["app", "--paradigm", "p300", "--port", "0", "--seed", "3"])
    assert args.func is run_app and args.paradigm == "p300" and args.seed == 3
    args = build_parser().parse_args(["--freqs", "13", "21", "17", "--gamma", "2.2"])
    assert args.freqs == [13.0, 21.0, 17.0] and args.paradigm == "ssvep"
    with pytest.raises(SystemExit):
        parser.parse_args(["app", "--paradigm", "mi"])


def test_the_parser_and_the_handler_import_without_aiohttp():
    """``bcicore --help`` builds this parser with the core install alone; the handler says
    which extra is missing and exits 3 (as every bcicore subcommand), without a traceback."""
    code = _NO_AIOHTTP + (
        "import argparse; from bcicore.app.cli import add_app_parser, run_app; "
        "p = argparse.ArgumentParser(prog='bcicore'); sub = p.add_subparsers(); "
        "add_app_parser(sub); args = p.parse_args(['app', '--port', '0']); "
        "sys.exit(args.func(args))")
    done = subprocess.run([sys.executable, "-c", code], env=_ENV, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 3, done.stderr
    assert "pip install 'bcicore[app]'" in done.stderr and "Traceback" not in done.stderr
    code = _NO_AIOHTTP + "import bcicore.app as a; print(a.SsvepScreens.paradigm); a.AppServer"
    done = subprocess.run([sys.executable, "-c", code], env=_ENV, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 1 and done.stdout.strip() == "ssvep"
    assert "ImportError: bcicore.app needs aiohttp>=" in done.stderr
    assert "bcicore[app]" in done.stderr


def _fetch(url):
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.read(), r.headers
    except urllib.error.HTTPError as e:
        return e.code, e.read(), e.headers


@needs_aiohttp
def test_the_command_prints_the_address_with_its_token_and_serves_until_interrupted():
    proc = subprocess.Popen([sys.executable, "-m", "bcicore.app", "--paradigm", "p300",
                             "--port", "0", "--no-markers"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_ENV)
    try:
        line = proc.stdout.readline()
        assert line.startswith("bcicore p300 page at http://127.0.0.1:"), line
        url = line.split(" at ", 1)[1].strip()
        base, token = url.split("?token=")
        assert base.endswith("/") and len(token) >= 43
        code, body, _ = _fetch(base + "status")
        assert code == 403 and b"token" in body
        code, body, _ = _fetch(f"{base}status?token={token}")
        status = json.loads(body)
        assert status["paradigm"] == "p300" and status["clients"] == 0
        code, body, headers = _fetch(url)
        assert code == 200 and headers["Cross-Origin-Opener-Policy"] == "same-origin"
        html = body.decode()
        assert "/static/app.js" in html and f'content="{token}"' in html
        code, body, _ = _fetch(f"{base}static/app.js?token={token}")
        assert code == 200 and b"requestAnimationFrame" in body
        assert _fetch(f"{base}static/..%2Fserver.py?token={token}")[0] == 404
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("argv, said", [
    (["--max-clients", "0"], "max_clients"),
    (["--plant-param", "noequals"], "bcicore app: --plant-param: expected KEY=VALUE"),
    (["--plant", "home", "--plant-param", "room=nowhere"],
     "bcicore app: --plant-param room: expected a Room or the name of a built-in room"),
])
def test_a_bad_option_is_said_without_a_traceback(argv, said):
    if "room=nowhere" in argv:
        pytest.importorskip("pymunk", reason="the navigation plant needs the robot extra")
    done = subprocess.run([sys.executable, "-m", "bcicore.app", "--port", "0",
                           "--no-markers", *argv], env=_ENV,
                          capture_output=True, text=True, timeout=120)
    if "bcicore[app]" in done.stderr:
        pytest.skip("the app extra (aiohttp) is not installed")
    assert done.returncode == 2 and said in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_plants_come_from_the_plugin_registry():
    pytest.importorskip("pymunk", reason="the navigation plant needs the robot extra")
    args = build_parser().parse_args(["--plant", "home", "--plant-param", "room=study2",
                                      "--plant-param", "speed=0.3"])
    assert parse_plant_params(args.plant_param) == {"room": "study2", "speed": 0.3}
    plant = make_plant(args.plant, parse_plant_params(args.plant_param))
    assert plant.room.name == "study2" and plant.walking is False  # waits for a command
    assert plant.speed == 0.3
    assert make_plant() is None
    with pytest.raises(ValidationError, match=r"--plant: expected one of \[.*'home'.*\] "
                                              r".*got 'no_such_plant'"):
        make_plant("no_such_plant")


def test_a_bad_plant_parameter_names_the_option_the_expectation_and_the_value():
    with pytest.raises(ValidationError, match=r"--plant-param: expected KEY=VALUE.*'room'"):
        parse_plant_params(["room"])
    with pytest.raises(ValidationError, match="given once"):
        parse_plant_params(["room=study1", "room=study2"])
    with pytest.raises(ValidationError, match="--plant-param: expected a plant") as err:
        make_plant(None, {"room": "study1"})
    assert err.value.argument == "--plant-param" and err.value.actual == {"room": "study1"}
    pytest.importorskip("pymunk", reason="the navigation plant needs the robot extra")
    with pytest.raises(ValidationError, match=r"--plant-param room: expected .*study1.*"
                                              r"got 'study3'") as err:
        make_plant("home", {"room": "study3"})
    assert err.value.argument == "--plant-param room" and err.value.actual == "study3"
    with pytest.raises(ValidationError, match=r"--plant-param: expected parameters of plant "
                                              r"'home' .*colour.*, got \['colour'\]"):
        make_plant("home", {"colour": "red"})


class _Chunks:
    sfreq = 100.0
    ch_names = ["a"]

    def __init__(self, n):
        self.n = n

    def read(self, timeout=None):
        if self.n == 0:
            return np.empty((1, 0)), np.empty(0)
        self.n -= 1
        return np.zeros((1, 10)), np.zeros(10)


class _EveryChunk:
    classes_ = (1.0,)

    def update(self, chunk, events=None):
        return [Decision(1.0, np.ones(1), 0.0, True)]


def test_feed_streams_a_source_through_a_detector_until_it_ends():
    seen = []
    assert feed(_Chunks(7), _EveryChunk(), seen.append) == 7 == len(seen)
    assert feed(_Chunks(7), _EveryChunk(), seen.append, duration=0.3) == 3
    for bad in ({"source": object()}, {"detector": object()}, {"on_decision": 3}):
        args = {"source": _Chunks(1), "detector": _EveryChunk(), "on_decision": print, **bad}
        with pytest.raises(ValidationError, match=next(iter(bad))):
            feed(**args)
    stop = threading.Event()
    stop.set()
    endless = _Chunks(10**9)
    assert feed(endless, _EveryChunk(), seen.append, stop=stop) == 0
    assert endless.n == 10**9  # a set stop ends the loop before any read
