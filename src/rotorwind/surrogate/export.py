"""Export of the trained networks and the loader the estimators use.

A checkpoint folder holds

- `surrogates_<sha12>.safetensors`: every tensor (stacked weights per group, input and output
  normalisation, the constant derivatives and the reference controls), float64;
- `manifest.json`: format version, the weights file's name and SHA-256, coefficient names, input
  ranges, normalisation, derivatives, the digest of the vehicle parameters they were trained
  from, the measured max errors, the training summary and library versions.

Writing is atomic: the weights go to a temporary file renamed (`os.replace`) to a name carrying
their hash, then the manifest is written the same way; an interrupted export leaves the previous
manifest pointing at the previous weights.  Reading uses `safetensors` only, never pickle, so a
pickled file (with or without code in it) is refused as "not a safetensors file".
"""

from __future__ import annotations

import hashlib
import json
import platform
from dataclasses import asdict
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import torch

from ..atomic import atomic_write
from ..errors import CheckpointError
from ..paths import CHECKPOINT_DIR
from ..vehicle.coefficients import ROTOR_NAMES, ROTOR_RATE_INPUTS, SHROUD_NAMES, SHROUD_RATE_INPUTS
from ..vehicle.params import VehicleParams, default_vehicle
from .networks import N_INPUTS, StackedMLP, layer_sizes, stacked_forward

FORMAT = "rotorwind-surrogates"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
GROUPS = ("shroud", "rotor")
NAMES = {"shroud": SHROUD_NAMES, "rotor": ROTOR_NAMES}
INPUTS = {"shroud": ("alpha", "k"), "rotor": ("alpha", "gamma")}
CONTROL_INPUTS = ("dA", "dB", "dC", "dP")
GAMMA_CONVENTION = (
    "gamma = V/(Omega R); gamma < 0 is the same flow with the velocity reversed: "
    "(u_r, w_r) = gamma Omega R (cos alpha, sin alpha), i.e. flight backwards with the opposite "
    "vertical component. Run-time models use gamma >= 0 with the sideslip rotation."
)
ZERO_RULE = (
    "A coefficient whose max |value| over its box is below zero_tol (by the axial symmetry) has "
    "out_mean = out_std = 0: its network returns exactly 0; its criterion is max |NN| == 0."
)
# Up to this many live networks, layer 2 is one block-diagonal (L H, L H) matmul instead of a
# batched (L, M, H) product: no layout copies of the (M, L H) activations, forward or reverse.
# Measured (fwd + input gradient, loaded 2-core machine, M = 800 / 5001 / 20000 samples):
# 2 networks 0.40 / 0.62 / 0.57 of the bmm path's time; 3: 0.98 / 0.85 / 0.85; 5: 1.04 / 1.25 /
# 0.98.  Kept at 2 (the accelerometer model's force networks, the VT), the 3- and 5-network
# sets of the EKF stay on the batched product.
_BLOCK_DIAG_MAX = 2
_VERSIONED = ("rotorwind", "torch", "lightning", "safetensors", "hydra-core", "numpy")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _atomic_write_bytes(path: Path, blob: bytes) -> None:
    atomic_write(path, lambda fh: fh.write(blob))


def group_tensors(net: StackedMLP, group: str, start: int) -> dict:
    s = slice(start, start + 6)
    out = {}
    for i, (w, b) in enumerate(zip(net.weights, net.biases, strict=True)):
        out[f"{group}.w{i}"] = w.detach()[s]
        out[f"{group}.b{i}"] = b.detach()[s]
    for k in ("in_lo", "in_hi", "out_mean", "out_std"):
        out[f"{group}.{k}"] = getattr(net, k)[s]
    return out


def expected_shapes(hidden) -> dict:
    sizes = layer_sizes(hidden)
    shapes = {}
    for g in GROUPS:
        for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
            shapes[f"{g}.w{i}"] = (6, a, b)
            shapes[f"{g}.b{i}"] = (6, 1, b)
        shapes[f"{g}.in_lo"] = shapes[f"{g}.in_hi"] = (6, 1, N_INPUTS)
        shapes[f"{g}.out_mean"] = shapes[f"{g}.out_std"] = (6, 1)
    shapes["rotor.controls_ref"] = (4,)
    shapes["rotor.rate_derivatives"] = (6, 3)
    shapes["rotor.control_derivatives"] = (6, 4)
    shapes["shroud.rate_derivatives"] = (6, 3)
    return shapes


def export_networks(
    net: StackedMLP,
    data,
    out_dir,
    metrics: dict | None = None,
    training: dict | None = None,
    params: VehicleParams | None = None,
) -> Path:
    """Write the twelve networks (shroud 0-5, rotor 6-11 of `net`) and the manifest.

    data: the `SurrogateData` they were trained on (normalisation, boxes, derivatives, digest).
    metrics: name -> {max_abs_err, max_abs_value, max_err_pct, ...} measured on held-out data.
    Returns the manifest path.
    """
    from safetensors.torch import save

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    der = data.derivatives
    tensors = {}
    for g, start in (("shroud", 0), ("rotor", 6)):
        tensors.update(group_tensors(net, g, start))
    tensors["rotor.controls_ref"] = der.controls_ref
    tensors["rotor.rate_derivatives"] = der.rotor_rate
    tensors["rotor.control_derivatives"] = der.rotor_control
    tensors["shroud.rate_derivatives"] = der.shroud_rate
    tensors = {k: v.detach().to(torch.float64).contiguous().clone() for k, v in tensors.items()}
    # No safetensors metadata: its header would list it in random (hash-map) order, and the
    # same networks must give the same bytes; the manifest carries the description.
    blob = save(tensors)
    sha = hashlib.sha256(blob).hexdigest()
    weights = out_dir / f"surrogates_{sha[:12]}.safetensors"
    _atomic_write_bytes(weights, blob)

    metrics = metrics or {}
    box = data.spec.box
    op = data.op
    groups = {}
    for g, start in (("shroud", 0), ("rotor", 6)):
        coeffs = []
        for j, name in enumerate(NAMES[g]):
            k = start + j
            entry = {
                "name": name,
                "zero_by_symmetry": bool(data.zero[k]),
                "out_mean": float(net.out_mean[k, 0]),
                "out_std": float(net.out_std[k, 0]),
            }
            entry.update(metrics.get(name, {}))
            coeffs.append(entry)
        groups[g] = {
            "inputs": list(INPUTS[g]),
            "input_units": ["rad", "-"],
            "input_range": {n: list(box[n]) for n in INPUTS[g]},
            "input_normalization": "x_n = 2 (x - lo) / (hi - lo) - 1 over input_range",
            "output_normalization": "y = out_mean + out_std * z",
            "coefficients": coeffs,
            "rate_derivative_inputs": list(
                ROTOR_RATE_INPUTS if g == "rotor" else SHROUD_RATE_INPUTS
            ),
            "rate_derivatives": (der.rotor_rate if g == "rotor" else der.shroud_rate).tolist(),
        }
    groups["rotor"].update(
        {
            "reference_point": {
                "speed_mps": op.speed,
                "altitude_m": op.altitude,
                "alpha": op.alpha,
                "gamma": op.gamma,
                "controls": list(op.controls),
                "description": "level trim of the analytic model",
            },
            "controls_ref": der.controls_ref.tolist(),
            "control_inputs": list(CONTROL_INPUTS),
            "control_derivatives": der.rotor_control.tolist(),
            "derivative_step": data.spec.derivative_step,
            "derivatives_note": "constant, by centred differences of the analytic rotor model "
            f"at the reference point (step {data.spec.derivative_step:g})",
        }
    )
    groups["shroud"]["derivatives_note"] = (
        "the stand-in shroud model's rate derivatives do not depend on (alpha, k): this matrix "
        "is exact over the whole box"
    )
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "weights_file": weights.name,
        "weights_sha256": sha,
        "vehicle_digest": data.vehicle_digest,
        "vehicle_params": asdict(params) if params is not None else None,
        "architecture": {
            "inputs": N_INPUTS,
            "hidden": list(net.hidden),
            "activation": "tanh",
            "output": "linear",
            "networks": 12,
            "dtype": "float64",
        },
        "box": {k: list(v) for k, v in box.items()},
        "gamma_convention": GAMMA_CONVENTION,
        "zero_rule": ZERO_RULE,
        "groups": groups,
        "training": training or {},
        "versions": versions(),
    }
    mpath = out_dir / MANIFEST
    _atomic_write_bytes(mpath, (json.dumps(manifest, indent=1) + "\n").encode())
    for old in out_dir.glob("surrogates_*.safetensors"):
        if old.name != weights.name:
            old.unlink(missing_ok=True)
    return mpath


class NetworkCoefficientSet:
    """The exported networks behind the `CoefficientSet` interface.

    `shroud(alpha, k)` and `rotor(alpha, gamma)` take float64 tensors (or numbers) of any
    broadcastable shape and return (..., 6), each group in one batched pass over its six stacked
    networks; differentiable in the inputs.  Attributes: vehicle_digest, controls_ref (4,),
    rotor_rate_derivatives (6, 3), rotor_control_derivatives (6, 4), shroud_rate_derivatives
    (6, 3), box (alpha/k/gamma -> (lo, hi), radians), names, max_errors, manifest, path.
    """

    def __init__(self, tensors: dict, manifest: dict, path: Path):
        self.manifest = manifest
        self.path = path
        self.vehicle_digest = manifest["vehicle_digest"]
        self.box = {k: tuple(v) for k, v in manifest["box"].items()}
        self.controls_ref = tensors["rotor.controls_ref"]
        self.rotor_rate_derivatives = tensors["rotor.rate_derivatives"]
        self.rotor_control_derivatives = tensors["rotor.control_derivatives"]
        self.shroud_rate_derivatives = tensors["shroud.rate_derivatives"]
        n_layers = len(manifest["architecture"]["hidden"]) + 1
        self._groups = {}
        for g in GROUPS:
            self._groups[g] = (
                [tensors[f"{g}.w{i}"] for i in range(n_layers)],
                [tensors[f"{g}.b{i}"] for i in range(n_layers)],
                tensors[f"{g}.in_lo"],
                tensors[f"{g}.in_hi"],
                tensors[f"{g}.out_mean"],
                tensors[f"{g}.out_std"],
            )
        # Networks of a coefficient that is zero by symmetry (out_std = out_mean = 0) return
        # exactly 0 with a zero gradient: they are skipped, not evaluated (4 of the 12).
        self._live = {
            g: [
                i
                for i in range(6)
                if float(self._groups[g][5][i].abs()) > 0 or float(self._groups[g][4][i].abs()) > 0
            ]
            for g in GROUPS
        }
        self._subsets = {}
        self._fused_cache = {}
        self.names = {g: NAMES[g] for g in GROUPS}
        self.max_errors = {
            c["name"]: c.get("max_err_pct")
            for g in GROUPS
            for c in manifest["groups"][g]["coefficients"]
        }

    def _subset(self, group, outputs):
        """The stacked parameters of the live networks among `outputs` (cached)."""
        key = (group, outputs)
        if key not in self._subsets:
            live = [i for i in self._live[group] if outputs is None or i in outputs]
            idx = torch.tensor(live, dtype=torch.long)
            ws, bs, *rest = self._groups[group]
            params = ([w[idx] for w in ws], [b[idx] for b in bs], *(t[idx] for t in rest))
            self._subsets[key] = (live, params)
        return self._subsets[key]

    def _fused(self, group, outputs):
        """`_subset`'s networks folded for `_evaluate` (cached): the input normalisation into
        the first layer, the output scaling and the placement in the six columns into the
        last.  Same networks to round-off (~1e-16), with 5 ops a pass instead of ~20.  Up to
        `_BLOCK_DIAG_MAX` networks, layer 2 is block-diagonal (w1 (L H, L H), b1 (L H,))."""
        key = (group, outputs)
        if key not in self._fused_cache:
            live, (ws, bs, lo, hi, mean, std) = self._subset(group, outputs)
            if len(ws) != 3:  # written for two hidden layers; others take the plain path
                self._fused_cache[key] = None
                return None
            L, H = len(live), ws[1].shape[-1]
            s = 2.0 / (hi - lo)  # (L, 1, 2): x_n = s x - (s lo + 1)
            w0 = ws[0] * s.transpose(1, 2)  # (L, 2, H)
            b0 = bs[0] - (s * lo + 1.0) @ ws[0]  # (L, 1, H)
            # Layer 1 of all L networks as one (2, L H) product, networks side by side.
            w0 = w0.permute(1, 0, 2).reshape(2, L * H).contiguous()
            b0 = b0.permute(1, 0, 2).reshape(L * H).contiguous()
            # Output layer: (L H, 6), network j's weights times its out_std in its column;
            # a zero-by-symmetry column has no weights and no bias, so it is exactly 0.
            w2 = torch.zeros(L * H, 6, dtype=torch.float64)
            c = torch.zeros(6, dtype=torch.float64)
            for j, i in enumerate(live):
                w2[j * H : (j + 1) * H, i] = std[j, 0] * ws[2][j, :, 0]
                c[i] = mean[j, 0] + std[j, 0] * bs[2][j, 0, 0]
            w1, b1 = ws[1].contiguous(), bs[1].contiguous()
            if L <= _BLOCK_DIAG_MAX:  # layer 2 as one (L H, L H) product on (M, L H) rows
                w1, b1 = torch.block_diag(*w1.unbind(0)), b1.reshape(L * H)
            self._fused_cache[key] = (L, H, w0, b0, w1, b1, w2, c)
        return self._fused_cache[key]

    def _evaluate(self, group, a, b, outputs=None):
        a = torch.as_tensor(a, dtype=torch.float64)
        b = torch.as_tensor(b, dtype=torch.float64)
        if a.shape != b.shape:
            a, b = torch.broadcast_tensors(a, b)
        fused = self._fused(group, outputs)
        if fused is None:
            return self._evaluate_reference(group, a, b, outputs)
        shape = a.shape
        L, H, w0, b0, w1, b1, w2, c = fused
        x = torch.stack((a.reshape(-1), b.reshape(-1)), -1)  # (M, 2)
        M = x.shape[0]
        if w1.dim() == 2:  # block-diagonal layer 2: no (L, M, H) layout copies either way
            h = torch.tanh(torch.addmm(b1, torch.tanh(torch.addmm(b0, x, w0)), w1))
            return torch.addmm(c, h, w2).reshape(*shape, 6)
        h = torch.tanh(torch.addmm(b0, x, w0)).view(M, L, H).transpose(0, 1)  # (L, M, H)
        h = torch.tanh(torch.baddbmm(b1, h, w1))
        return torch.addmm(c, h.transpose(0, 1).reshape(M, L * H), w2).reshape(*shape, 6)

    def _evaluate_reference(self, group, a, b, outputs=None):
        """The unfolded evaluation through `stacked_forward` (the trained module's path),
        kept to test `_evaluate` against."""
        a = torch.as_tensor(a, dtype=torch.float64)
        b = torch.as_tensor(b, dtype=torch.float64)
        a, b = torch.broadcast_tensors(a, b)
        shape = a.shape
        live, params = self._subset(group, outputs)
        x = torch.stack((a.reshape(-1), b.reshape(-1)), -1).unsqueeze(0).expand(len(live), -1, -1)
        y = stacked_forward(x, *params).reshape(len(live), *shape)
        zero = torch.zeros(shape, dtype=torch.float64)
        cols = [zero] * 6
        for j, i in enumerate(live):
            cols[i] = y[j]
        return torch.stack(cols, -1)

    def shroud(self, alpha, k, outputs=None):
        """(C_x, C_y, C_z, C_l, C_m, C_n) at zero rates, shape (..., 6).  `outputs`: a tuple
        of the indices wanted (the others come back 0), None for all."""
        return self._evaluate("shroud", alpha, k, outputs)

    def rotor(self, alpha, gamma, outputs=None):
        """(C_xT, C_yT, C_zT, C_lT, C_mT, C_nT) at zero rates and controls_ref, (..., 6);
        `outputs` as for `shroud`."""
        return self._evaluate("rotor", alpha, gamma, outputs)

    def stacked(self) -> StackedMLP:
        """The twelve networks as one `StackedMLP` (shroud 0-5, rotor 6-11)."""
        hidden = self.manifest["architecture"]["hidden"]
        net = StackedMLP(12, hidden)
        with torch.no_grad():
            for i in range(len(hidden) + 1):
                net.weights[i].copy_(torch.cat([self._groups[g][0][i] for g in GROUPS]))
                net.biases[i].copy_(torch.cat([self._groups[g][1][i] for g in GROUPS]))
            for j, k in enumerate(("in_lo", "in_hi", "out_mean", "out_std")):
                getattr(net, k).copy_(torch.cat([self._groups[g][2 + j] for g in GROUPS]))
        return net


def _fail(path, what):
    raise CheckpointError(f"surrogate checkpoint {path}: {what}")


def load_coefficient_set(path=None, params: VehicleParams | None = None) -> NetworkCoefficientSet:
    """Load and check exported networks (default: the shipped `checkpoints/`).

    path: a checkpoint folder or its manifest.json.  params: the vehicle the caller simulates or
    estimates with (default: the shipped vehicle config); its digest must equal the one the
    networks were trained from.  Raises CheckpointError naming the problem: missing or corrupt
    files, a modified weights file, wrong tensor names or shapes, wrong coefficient names, or a
    vehicle-parameter mismatch.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load as st_load

    path = Path(CHECKPOINT_DIR if path is None else path)
    mpath = path / MANIFEST if path.is_dir() else path
    if not mpath.is_file():
        _fail(
            mpath,
            "missing (no manifest.json there); train and export with "
            "`python scripts/train.py` or pass the checkpoint folder",
        )
    try:
        manifest = json.loads(mpath.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        _fail(mpath, f"the manifest is not valid JSON (corrupt?): {exc}")
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        _fail(mpath, f"not a {FORMAT} manifest")
    if manifest.get("format_version") != FORMAT_VERSION:
        _fail(
            mpath,
            f"format_version {manifest.get('format_version')!r} is not the supported "
            f"{FORMAT_VERSION}; re-export with this version of rotorwind",
        )
    try:
        hidden = [int(h) for h in manifest["architecture"]["hidden"]]
        wfile = mpath.parent / manifest["weights_file"]
        sha = manifest["weights_sha256"]
        digest = manifest["vehicle_digest"]
        groups = manifest["groups"]
        box = manifest["box"]
    except (KeyError, TypeError, ValueError) as exc:
        _fail(mpath, f"the manifest lacks a required entry: {exc!r}")
    P = params if params is not None else default_vehicle()
    if digest != P.digest():
        _fail(
            mpath,
            f"vehicle parameter mismatch: the networks were trained for vehicle digest "
            f"{digest}, the vehicle given has digest {P.digest()}; retrain with "
            "`python scripts/train.py` for these parameters",
        )
    if not wfile.is_file():
        _fail(mpath, f"the weights file {wfile.name} is missing")
    if _sha256(wfile) != sha:
        _fail(
            wfile,
            "SHA-256 mismatch with the manifest: the weights file is corrupt or was "
            "modified after export",
        )
    blob = wfile.read_bytes()
    try:
        tensors = st_load(blob)
    except (SafetensorError, ValueError, RuntimeError, OSError) as exc:
        _fail(wfile, f"not a safetensors file (pickled or corrupt files are refused): {exc}")
    shapes = expected_shapes(hidden)
    if set(tensors) != set(shapes):
        missing, extra = sorted(set(shapes) - set(tensors)), sorted(set(tensors) - set(shapes))
        _fail(wfile, f"tensor names do not match: missing {missing}, unexpected {extra}")
    for k, shape in shapes.items():
        t = tensors[k]
        if tuple(t.shape) != shape:
            _fail(wfile, f"tensor {k} has shape {tuple(t.shape)}, expected {shape}")
        if t.dtype != torch.float64:
            _fail(wfile, f"tensor {k} has dtype {t.dtype}, expected float64")
        if not bool(torch.isfinite(t).all()):
            _fail(wfile, f"tensor {k} has non-finite values")
    for g in GROUPS:
        got = [c.get("name") for c in groups.get(g, {}).get("coefficients", [])]
        if tuple(got) != NAMES[g]:
            _fail(mpath, f"{g} coefficient names {got} do not match {list(NAMES[g])}")
        lo, hi = tensors[f"{g}.in_lo"][:, 0, :], tensors[f"{g}.in_hi"][:, 0, :]
        for j, inp in enumerate(INPUTS[g]):
            rng = torch.tensor(box[inp], dtype=torch.float64)
            if not (
                torch.equal(lo[:, j], rng[0].expand(6)) and torch.equal(hi[:, j], rng[1].expand(6))
            ):
                _fail(
                    mpath,
                    f"{g} input range of {inp} in the manifest does not match the "
                    "weights file's normalisation",
                )
        for c, std in zip(groups[g]["coefficients"], tensors[f"{g}.out_std"][:, 0], strict=True):
            if bool(c.get("zero_by_symmetry")) != bool(std == 0):
                _fail(mpath, f"{c['name']}: zero_by_symmetry disagrees with out_std = {float(std)}")
    return NetworkCoefficientSet(tensors, manifest, mpath)
