"""`load_detector`: shipped names, `module:attribute` plug-ins, and every refusal as one clear error."""

from __future__ import annotations

import sys
import textwrap
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from detectors.base import Detector
from detectors.errors import DetectorSpecError, ModelFileError
from detectors.modelfile import load_model, save_model
from detectors.registry import load_detector

PLUGIN = textwrap.dedent(
    """
    import numpy as np
    from detectors.base import DetectorIdentity, DetectorInput

    class Mean:
        '''Slip probability from the window's last sample rising above its first.'''
        def __init__(self, model):
            self.model = model
        @property
        def input(self):
            return DetectorInput(window=40)
        @property
        def identity(self):
            return DetectorIdentity(name="slipplug:Mean", model_path=str(self.model or ""))
        def predict(self, windows):
            rise = windows[:, -1, :].mean(axis=1) - windows[:, 0, :].mean(axis=1)
            return (rise > 0).astype(np.float32)

    def not_a_detector(model):
        return object()

    def broken(model):
        raise RuntimeError("the plug-in's own failure")

    def bad_input(model):
        d = Mean(model)
        type(d).input = property(lambda self: DetectorInput(window=0))
        return d

    class Raising(Mean):
        @property
        def identity(self):
            raise KeyError("no identity")

    NUMBER = 3
    """
)


@pytest.fixture
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    (tmp_path / "slipplug.py").write_text(PLUGIN, encoding="utf-8")
    (tmp_path / "slipbroken.py").write_text("import no_such_module_of_slipkit\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "slipplug"
    for name in ("slipplug", "slipbroken"):
        sys.modules.pop(name, None)


def _psd_model(path: Path, *, window: int = 100, channels: range | list[int] = range(6)) -> Path:
    save_model(
        path,
        kind="psd",
        window=window,
        channels=channels,
        arrays={
            "threshold": np.float64(5.0),
            "band_hz": np.array([10.0, 50.0]),
            "segment": np.int64(50),
            "rate_hz": np.float64(100.0),
        },
        normalisation={"detrend": "linear"},
        card={"dataset_sha256": "0" * 64},
    )
    return path


def test_a_plugin_loads_from_module_attribute(plugin: str, tmp_path: Path) -> None:
    detector = load_detector(f"{plugin}:Mean", tmp_path / "anything.bin", window=40)
    assert isinstance(detector, Detector)
    assert detector.identity.name == "slipplug:Mean"
    windows = np.zeros((2, 40, 6), np.float32)
    windows[0, -1] = 5.0
    np.testing.assert_array_equal(detector.predict(windows), [1.0, 0.0])


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("nope", "not a shipped detector (psd, tcn) nor module:attribute"),
        ("slipplug:", "nor module:attribute"),
        ("no_such_module_of_slipkit:Det", "cannot import 'no_such_module_of_slipkit': ModuleNotFoundError"),
        ("slipbroken:Det", "cannot import 'slipbroken': ModuleNotFoundError"),
        ("slipplug:Missing", "has no attribute 'Missing'"),
        ("slipplug:NUMBER", "is not a class or factory"),
        ("slipplug:not_a_detector", "returned 'object', not a detector"),
        ("slipplug:broken", "creating it failed: RuntimeError: the plug-in's own failure"),
        ("slipplug:bad_input", "is not windows of >= 1 sample"),
        ("slipplug:Raising", "reading its protocol failed: KeyError"),
    ],
)
def test_bad_specs_are_one_clear_error(plugin: str, spec: str, match: str) -> None:
    with pytest.raises(DetectorSpecError) as info:
        load_detector(spec, None)
    assert match in str(info.value)
    assert "\n" not in str(info.value)


def test_a_plugin_for_another_window_is_refused(plugin: str) -> None:
    with pytest.raises(ModelFileError, match="reads windows of 40 samples, not 100"):
        load_detector(f"{plugin}:Mean", None, window=100)


def test_the_shipped_psd_loads_its_model(tmp_path: Path) -> None:
    path = _psd_model(tmp_path / "psd.npz")
    detector = load_detector("psd", path, window=100)
    assert detector.input.window == 100 and detector.input.channels == tuple(range(6))
    assert detector.identity.model_path == str(path) and len(detector.identity.model_sha256) == 64
    assert detector.identity.details["threshold"] == "5"


def test_a_shipped_detector_needs_a_model_file() -> None:
    with pytest.raises(ModelFileError, match="--detector tcn needs a model file"):
        load_detector("tcn", None)


def test_model_of_another_kind_window_or_channels_is_refused(tmp_path: Path) -> None:
    psd = _psd_model(tmp_path / "psd.npz")
    with pytest.raises(ModelFileError, match="a 'psd' model, not a 'tcn' one"):
        load_detector("tcn", psd)
    with pytest.raises(ModelFileError, match="windows of 100 samples, not 50"):
        load_detector("psd", psd, window=50)
    five = _psd_model(tmp_path / "five.npz", channels=[0, 1, 2, 3, 4])
    with pytest.raises(ModelFileError, match="a model for 5 channels"):
        load_detector("psd", five)


def test_corrupt_missing_and_foreign_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="no such model file"):
        load_detector("psd", tmp_path / "missing.npz")
    with pytest.raises(ModelFileError, match="is a directory"):
        load_detector("psd", tmp_path)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 4)
    with pytest.raises(ModelFileError, match="not a readable model file"):
        load_detector("psd", junk)
    good = _psd_model(tmp_path / "good.npz")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ModelFileError, match="not a readable model file"):
        load_detector("psd", truncated)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.zeros(3))
    with pytest.raises(ModelFileError, match="not a slipkit model file"):
        load_detector("psd", foreign)
    bad_meta = tmp_path / "badmeta.npz"
    np.savez(bad_meta, meta=np.array("{not json"))
    with pytest.raises(ModelFileError, match="is not JSON"):
        load_detector("psd", bad_meta)


def test_a_model_missing_an_array_names_it(tmp_path: Path) -> None:
    path = _psd_model(tmp_path / "psd.npz")
    stripped = tmp_path / "stripped.npz"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if item.filename != "threshold.npy":
                dst.writestr(item, src.read(item))
    with pytest.raises(ModelFileError, match="has no array 'threshold'"):
        load_detector("psd", stripped)


def test_saving_is_atomic_and_reads_back(tmp_path: Path) -> None:
    path = _psd_model(tmp_path / "psd.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["psd.npz"]  # no temporary left behind
    model = load_model(path, "psd", window=100, channels=range(6))
    assert model.meta["format"] == 1 and model.meta["normalisation"] == {"detrend": "linear"}
    assert float(model.array("threshold")) == 5.0 and model.channels == tuple(range(6))
