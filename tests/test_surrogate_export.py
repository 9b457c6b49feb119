"""Export -> load: identical outputs, the CoefficientSet interface, refusals with clear messages."""

import dataclasses
import hashlib
import json
import os
import pickle
import shutil
from pathlib import Path

import pytest
import torch
from surrogate_fixtures import random_networks, tiny_data

from rotorwind.errors import CheckpointError
from rotorwind.surrogate import export as ex
from rotorwind.surrogate.export import export_networks, load_coefficient_set
from rotorwind.surrogate.module import group_forward
from rotorwind.vehicle.params import default_vehicle


@pytest.fixture
def exported(tmp_path):
    data = tiny_data()
    net = random_networks(data)
    export_networks(
        net, data, tmp_path / "ck", metrics={"Cx": {"max_err_pct": 0.5}}, params=default_vehicle()
    )
    return tmp_path / "ck", net, data


def manifest_of(folder):
    return json.loads((folder / "manifest.json").read_text())


def rewrite_weights(folder, blob):
    """Replace the weights file and make the manifest's hash agree (reach the parser)."""
    m = manifest_of(folder)
    (folder / m["weights_file"]).write_bytes(blob)
    m["weights_sha256"] = hashlib.sha256(blob).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(m))


def test_round_trip_gives_identical_outputs(exported):
    folder, net, data = exported
    cs = load_coefficient_set(folder)
    for g, fn in (("shroud", cs.shroud), ("rotor", cs.rotor)):
        x = data.splits["grid"].x[0 if g == "shroud" else 6]
        ref = group_forward(net, g, x)
        assert torch.equal(cs._evaluate_reference(g, x[:, 0], x[:, 1]), ref)
        # the folded fast path (issue 14): the same networks to round-off
        assert float((fn(x[:, 0], x[:, 1]) - ref).abs().max()) <= 1e-12
    assert torch.equal(cs.controls_ref, data.derivatives.controls_ref)
    assert torch.equal(cs.rotor_rate_derivatives, data.derivatives.rotor_rate)
    assert torch.equal(cs.rotor_control_derivatives, data.derivatives.rotor_control)
    assert torch.equal(cs.shroud_rate_derivatives, data.derivatives.shroud_rate)
    assert cs.box == {k: tuple(v) for k, v in data.spec.box.items()}
    assert cs.vehicle_digest == default_vehicle().digest()
    assert cs.max_errors["Cx"] == 0.5
    # the stacked view reproduces the exported networks
    restacked = cs.stacked()
    for a, b in zip(restacked.parameters(), net.parameters(), strict=True):
        assert torch.equal(a, b)


def test_any_batch_shape_and_broadcasting(exported):
    cs = load_coefficient_set(exported[0])
    a = torch.linspace(-1, 1, 12, dtype=torch.float64).reshape(3, 4)
    assert cs.shroud(a, torch.full_like(a, 1.5)).shape == (3, 4, 6)
    assert cs.rotor(a, 0.1).shape == (3, 4, 6)
    assert cs.rotor(torch.tensor(0.1, dtype=torch.float64), 0.2).shape == (6,)
    one = cs.rotor(a[1, 2], torch.tensor(0.1, dtype=torch.float64))
    assert torch.allclose(one, cs.rotor(a, 0.1)[1, 2], rtol=0, atol=1e-15)


def test_zero_networks_give_exact_zeros(exported):
    cs = load_coefficient_set(exported[0])
    a = torch.linspace(-1.5, 1.5, 50, dtype=torch.float64)
    s, r = cs.shroud(a, torch.full_like(a, 1.0)), cs.rotor(a, torch.full_like(a, 0.2))
    assert bool((s[:, [1, 3, 5]] == 0).all()) and bool((r[:, 1] == 0).all())


def test_files_are_written_atomically_and_old_weights_removed(exported, monkeypatch):
    folder, net, data = exported
    first = manifest_of(folder)["weights_file"]
    net2 = random_networks(data, seed=1)
    export_networks(net2, data, folder)
    files = sorted(p.name for p in folder.iterdir())
    assert files == sorted(["manifest.json", manifest_of(folder)["weights_file"]])
    assert manifest_of(folder)["weights_file"] != first
    # an export interrupted before the manifest is replaced leaves a loadable previous export
    good = manifest_of(folder)
    real_replace = os.replace

    def failing_replace(src, dst):
        if str(dst).endswith("manifest.json"):
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        export_networks(random_networks(data, seed=2), data, folder)
    monkeypatch.undo()
    assert manifest_of(folder) == good
    assert not list(folder.glob(".*.tmp"))
    load_coefficient_set(folder)


def test_missing_checkpoint_is_refused(tmp_path, exported):
    with pytest.raises(CheckpointError, match="missing"):
        load_coefficient_set(tmp_path / "nowhere")
    folder = exported[0]
    (folder / manifest_of(folder)["weights_file"]).unlink()
    with pytest.raises(CheckpointError, match="weights file .* is missing"):
        load_coefficient_set(folder)


def test_corrupt_manifest_is_refused(exported):
    folder = exported[0]
    (folder / "manifest.json").write_text('{"format": "rotorwind-surr')
    with pytest.raises(CheckpointError, match="not valid JSON"):
        load_coefficient_set(folder)


def test_tampered_weights_are_refused(exported):
    folder = exported[0]
    w = folder / manifest_of(folder)["weights_file"]
    blob = bytearray(w.read_bytes())
    blob[-5] ^= 0x01
    w.write_bytes(bytes(blob))
    with pytest.raises(CheckpointError, match="SHA-256 mismatch"):
        load_coefficient_set(folder)


def test_other_vehicle_is_refused(exported):
    P = default_vehicle()
    other = dataclasses.replace(P, mass=P.mass + 1.0)
    with pytest.raises(CheckpointError, match="vehicle parameter mismatch"):
        load_coefficient_set(exported[0], other)


def test_wrong_shapes_and_names_are_refused(exported):
    from safetensors.torch import load, save

    folder = exported[0]
    w = folder / manifest_of(folder)["weights_file"]
    tensors = load(w.read_bytes())
    bad = dict(tensors)
    bad["rotor.w1"] = torch.zeros(6, 20, 19, dtype=torch.float64)
    rewrite_weights(folder, save(bad))
    with pytest.raises(CheckpointError, match=r"rotor\.w1 has shape"):
        load_coefficient_set(folder)
    bad = dict(tensors)
    del bad["shroud.out_std"]
    rewrite_weights(folder, save(bad))
    with pytest.raises(CheckpointError, match="tensor names do not match"):
        load_coefficient_set(folder)
    rewrite_weights(folder, save(tensors))
    m = manifest_of(folder)
    m["groups"]["rotor"]["coefficients"][0]["name"] = "CdT"
    (folder / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match="coefficient names"):
        load_coefficient_set(folder)


class _Payload:
    """Pickling this runs code on load (it would create the flag file)."""

    def __init__(self, flag):
        self.flag = flag

    def __reduce__(self):
        return (Path.touch, (Path(self.flag),))


def test_pickled_file_with_code_is_refused(exported, tmp_path):
    folder = exported[0]
    flag = tmp_path / "code_ran"
    rewrite_weights(folder, pickle.dumps({"shroud.w0": _Payload(flag)}))
    with pytest.raises(CheckpointError, match="not a safetensors file"):
        load_coefficient_set(folder)
    assert not flag.exists()
    # a torch.save file (a zip of pickles) is refused too
    path = tmp_path / "t.pt"
    torch.save({"shroud.w0": torch.zeros(6, 2, 20)}, path)
    rewrite_weights(folder, path.read_bytes())
    with pytest.raises(CheckpointError, match="not a safetensors file"):
        load_coefficient_set(folder)


def test_manifest_box_must_match_the_weights(exported):
    folder = exported[0]
    m = manifest_of(folder)
    m["box"]["gamma"] = [-0.5, 0.5]
    (folder / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match="input range of gamma"):
        load_coefficient_set(folder)


def test_manifest_documents_the_conventions(exported):
    m = manifest_of(exported[0])
    assert "backwards" in m["gamma_convention"]
    assert "max |NN| == 0" in m["zero_rule"]
    assert m["architecture"]["hidden"] == [20, 20]
    assert m["groups"]["rotor"]["reference_point"]["speed_mps"] == 30.0
    assert {"torch", "lightning", "safetensors", "python"} <= set(m["versions"])
    zero = [
        c["name"]
        for g in ("shroud", "rotor")
        for c in m["groups"][g]["coefficients"]
        if c["zero_by_symmetry"]
    ]
    assert zero == ["Cy", "Cl", "Cn", "CyT"]


def test_export_copy_is_self_contained(exported, tmp_path):
    dest = tmp_path / "copy"
    shutil.copytree(exported[0], dest)
    load_coefficient_set(dest / "manifest.json")
    assert ex.MANIFEST == "manifest.json"
