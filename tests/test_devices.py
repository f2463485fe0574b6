"""Devices: one resolver behind load_model, the weight loaders, the environments, train.device and every --device."""

from __future__ import annotations

import pytest
import torch

import activescene
import activescene.models.io as model_io
from activescene.active.frame_model import FrameModel
from activescene.cli import build_parser, main
from activescene.devices import parse_device, resolve_device
from activescene.errors import ConfigError
from activescene.models.io import load
from activescene.train import distributed
from conftest import tiny_run_config

DEVICE_VERBS = ["evaluate", "evaluate-active", "search-plan"]
"""The CLI verbs with a --device."""


@pytest.fixture
def cpu_only(monkeypatch):
    """This machine as one with neither CUDA nor MPS, whatever it has."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 0)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)


@pytest.fixture
def two_gpus(monkeypatch):
    """This machine as one with two CUDA devices (only resolution is tried: nothing is put on them)."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)


def _error(call, *args, **kwargs) -> str:
    with pytest.raises(ConfigError) as info:
        call(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message, message
    return message


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("cpu", torch.device("cpu")),
        ("cpu:0", torch.device("cpu")),
        (torch.device("cpu"), torch.device("cpu")),
        (torch.device("cpu:0"), torch.device("cpu")),
        ("auto", torch.device("cpu")),
    ],
)
def test_cpu_names_resolve_to_the_cpu(cpu_only, name, expected):
    dev = resolve_device(name)
    assert isinstance(dev, torch.device) and dev == expected
    assert torch.zeros(1).to(dev).device == dev  # cpu:0 becomes cpu, so devices compare equal to a tensor's


def test_resolves_on_this_machine_without_patching():
    dev = resolve_device("auto")
    assert dev.type == ("cuda" if torch.cuda.is_available() else "mps" if torch.backends.mps.is_available() else "cpu")
    assert resolve_device("cpu:0") == torch.device("cpu")


def test_auto_prefers_cuda_then_mps(monkeypatch, two_gpus):
    assert resolve_device("auto") == torch.device("cuda")
    assert resolve_device() == torch.device("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: True)
    assert resolve_device("auto") == torch.device("mps")
    assert resolve_device("mps") == torch.device("mps")


def test_cuda_names_and_indices(two_gpus):
    assert resolve_device("cuda") == torch.device("cuda")
    assert resolve_device("cuda:1") == torch.device("cuda", 1)
    assert resolve_device(torch.device("cuda", 0)) == torch.device("cuda", 0)
    message = _error(resolve_device, "cuda:3")
    assert message.startswith("device 'cuda:3': this machine has 2 CUDA devices (cuda:0 to cuda:1)"), message
    assert "cuda:3" in _error(resolve_device, torch.device("cuda", 3))


@pytest.mark.parametrize(
    "name",
    [
        "tpu",
        "gpu",
        "cuda:x",
        "cuda:",
        "cuda:-1",
        "CUDA",
        "",
        " cpu",
        "cpu:1",
        "mps:1",
        "cuda:0:1",
        0,
        None,
        torch.device("meta"),
    ],
)
def test_malformed_names_are_refused_naming_the_value(name):
    message = _error(resolve_device, name)
    shown = repr(str(name)) if isinstance(name, torch.device) else repr(name)
    assert message.startswith(f"device {shown}: "), message
    # the syntax is refused whatever the machine has
    assert _error(parse_device, name) == message


def test_the_malformed_message_lists_what_is_accepted():
    assert _error(resolve_device, "tpu") == "device 'tpu': expected cpu, cuda or cuda:N (also auto, mps and cpu:0)"


def test_absent_devices_are_refused(cpu_only):
    assert _error(resolve_device, "cuda") == (
        "device 'cuda': no CUDA device on this machine (torch.cuda.is_available() is False); use 'cpu' or 'auto'"
    )
    assert _error(resolve_device, "cuda:0").startswith("device 'cuda:0': no CUDA device on this machine")
    assert _error(resolve_device, torch.device("cuda", 1)).startswith("device 'cuda:1': no CUDA device")
    assert _error(resolve_device, "mps") == (
        "device 'mps': no MPS device on this machine (torch.backends.mps.is_available() is False); use 'cpu' or 'auto'"
    )
    assert parse_device("cuda:3") == torch.device("cuda", 3)  # the spelling alone is fine: a config for elsewhere


def test_a_config_field_reads_as_every_config_error(cpu_only):
    assert _error(parse_device, "tpu", "train.device").startswith("train.device: expected auto, cpu or cuda")
    assert "got 'tpu'" in _error(parse_device, "tpu", "train.device")
    message = _error(resolve_device, "cuda", "train.device")
    assert message.startswith("train.device: cuda, but no CUDA device on this machine"), message


def test_load_model_on_an_absent_device_is_a_device_error(cpu_only, monkeypatch):
    def no_reading(*args, **kwargs):
        raise AssertionError("weights were read before the device was checked")

    monkeypatch.setattr(model_io, "load_file", no_reading)
    message = _error(activescene.load_model, "cpu-small", device="cuda")
    assert message.startswith("device 'cuda': no CUDA device on this machine"), message
    assert "weights" not in message
    assert "'mps'" in _error(activescene.load_model, "cpu-small", device="mps")
    assert "'tpu'" in _error(activescene.load_model, "cpu-small", device="tpu")
    assert "'cuda:x'" in _error(load, "cpu-small", "cuda:x")
    assert "'cuda'" in _error(load, "cpu-small", "cuda")
    assert "'gpu'" in _error(model_io.load_state_dict, model_io.bundled_path("cpu-small"), "gpu")


@pytest.mark.parametrize("name", ["cpu:0", "auto", torch.device("cpu")])
def test_load_model_on_the_cpu(cpu_only, name):
    model = activescene.load_model("cpu-small", device=name)
    assert model.device == torch.device("cpu")
    assert {p.device for p in model.network.parameters()} == {torch.device("cpu")}
    scene = model.observe()
    size = model.config.resolution
    scene.perceive(torch.zeros(size, size, 3, dtype=torch.uint8).numpy(), torch.ones(size, size).numpy())
    assert scene.embedding.shape == (model.network.embedding_size,)


def test_the_environment_checks_its_device_first(cpu_only, monkeypatch):
    monkeypatch.setattr(model_io, "load_file", lambda *a, **k: pytest.fail("weights read before the device check"))
    assert "'cuda'" in _error(FrameModel, "cpu-small", "cuda", "frame", False, "loss")
    assert "'tpu'" in _error(FrameModel, "cpu-small", "tpu", "frame", False, "loss")


def test_train_device(cpu_only, tmp_path):
    for name in ("auto", "cpu", "cpu:0", "cuda", "cuda:1", "mps"):  # the spelling: the machine is checked at setup
        tiny_run_config(tmp_path, device=name).validate()
    message = _error(tiny_run_config, tmp_path, device="tpu")  # validated as it is read
    assert message == "train.device: expected auto, cpu or cuda (also cuda:N, mps and cpu:0), got 'tpu'"
    assert distributed.setup("cpu:0").device == torch.device("cpu")
    assert distributed.setup("auto").device == torch.device("cpu")
    assert _error(distributed.setup, "cuda").startswith("train.device: cuda, but no CUDA device")
    assert _error(distributed.setup, "mps").startswith("train.device: mps, but no MPS device")


@pytest.mark.parametrize("verb", DEVICE_VERBS)
@pytest.mark.parametrize(
    ("device", "expected"),
    [
        ("mps", "device 'mps': no MPS device on this machine"),
        ("cuda", "device 'cuda': no CUDA device on this machine"),
        ("tpu", "device 'tpu': expected cpu, cuda or cuda:N"),
        ("cuda:x", "device 'cuda:x': expected cpu, cuda or cuda:N"),
    ],
)
def test_every_device_option_gives_the_same_line(cpu_only, verb, device, expected, tmp_path, capsys):
    code = main([verb, "cpu-small", "--data", str(tmp_path), "--device", device])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert code == 2
    assert len(lines) == 1 and f"activescene {verb}: error: argument --device: {expected}" in lines[0], err
    assert "Traceback" not in err and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("verb", DEVICE_VERBS)
def test_every_device_option_takes_the_same_names(cpu_only, verb):
    for name in ("cpu", "cpu:0", "auto"):
        args = build_parser().parse_args([verb, "cpu-small", "--data", "x", "--device", name])
        assert args.device == torch.device("cpu")
    assert build_parser().parse_args([verb, "cpu-small", "--data", "x"]).device == torch.device("cpu")
