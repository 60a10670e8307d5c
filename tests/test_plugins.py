"""Plugin registry, including discovery of a real installed third-party distribution."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

import bcicore.plugins as plugins
from bcicore.errors import PluginError, ValidationError


def test_builtin_detectors_are_available_and_build():
    names = plugins.available("detector")
    assert {"ssvep-welch", "ssvep-tdcca", "ssvep-cca-lr"} <= set(names)
    det = plugins.create("detector", "ssvep-welch", sfreq=256.0, freqs=(13.0, 17.0, 21.0))
    assert det.sfreq == 256.0 and tuple(det.freqs) == (13.0, 17.0, 21.0)


def test_unknown_kind_and_name_raise_plugin_error_naming_them():
    with pytest.raises(PluginError, match="kind"):
        plugins.available("nonsense")
    with pytest.raises(PluginError, match="no-such-detector"):
        plugins.create("detector", "no-such-detector")


def test_register_rejects_duplicates_and_bad_arguments():
    class Thing:
        def __init__(self, x=1):
            self.x = x

    plugins.register("regressor", "test-thing", Thing)
    try:
        assert plugins.create("regressor", "test-thing", x=3).x == 3
        with pytest.raises(PluginError, match="already registered"):
            plugins.register("regressor", "test-thing", lambda: None)
        plugins.register("regressor", "test-thing", dict, overwrite=True)
        assert plugins.create("regressor", "test-thing", a=1) == {"a": 1}
    finally:
        plugins._registry["regressor"].pop("test-thing", None)
    with pytest.raises(ValidationError, match="name"):
        plugins.register("regressor", "", Thing)
    with pytest.raises(ValidationError, match="factory"):
        plugins.register("regressor", "not-callable", 42)


def _install_tiny_distribution(tmp_path, entry_name: str, target: str):
    src = tmp_path / "src"
    (src / "tinyplugin").mkdir(parents=True)
    (src / "tinyplugin" / "__init__.py").write_text(textwrap.dedent("""
        class EchoDetector:
            def __init__(self, sfreq=256.0, gain=1.0):
                self.sfreq = sfreq
                self.gain = gain
            def update(self, chunk):
                return []
            def reset(self):
                pass
    """))
    (src / "pyproject.toml").write_text(textwrap.dedent(f"""
        [build-system]
        requires = ["setuptools>=61"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "tinyplugin-{entry_name.replace(':', '-')}"
        version = "0.0.1"
        [project.entry-points."bcicore.plugins"]
        "{entry_name}" = "{target}"
        [tool.setuptools]
        packages = ["tinyplugin"]
    """))
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
         "--no-build-isolation", "--target", str(site), str(src)],
        check=True, capture_output=True, text=True,
    )
    return site


@pytest.fixture
def installed_site(tmp_path, monkeypatch):
    def install(entry_name, target="tinyplugin:EchoDetector"):
        site = _install_tiny_distribution(tmp_path, entry_name, target)
        monkeypatch.syspath_prepend(str(site))
        plugins.refresh()
        return site

    yield install
    plugins._registry["detector"].pop("tiny-echo", None)
    sys.modules.pop("tinyplugin", None)
    plugins.refresh()


def test_entry_point_of_an_installed_distribution_is_discovered(installed_site):
    site = installed_site("detector:tiny-echo")
    assert any(p.name.endswith(".dist-info") for p in site.iterdir())
    assert "tiny-echo" in plugins.available("detector")
    det = plugins.create("detector", "tiny-echo", gain=2.5)
    assert type(det).__module__ == "tinyplugin" and det.gain == 2.5
    assert det.update(None) == []


def test_malformed_entry_point_name_raises(installed_site):
    installed_site("detector")  # no ':name' part
    with pytest.raises(PluginError, match="kind:name"):
        plugins.available("detector")


def test_broken_entry_point_target_raises_naming_it(installed_site):
    installed_site("detector:tiny-broken", target="tinyplugin:DoesNotExist")
    with pytest.raises(PluginError, match="tiny-broken"):
        plugins.available("detector")
