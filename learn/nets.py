"""Multilayer perceptrons for the learned maps: the pose map z = g(R) and the force compensator h(L, F_t, F^).

The network normalises its input and de-normalises its output with statistics
of the training data. Those statistics are `Stat` variables: saved with the
weights, but not `nnx.Param`, so an optimiser over `nnx.Param` leaves them alone.
Batching over leading axes is built in (x of shape (..., in_dim)).
"""

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from tendonsim.errors import InputError

ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "tanh": jnp.tanh, "silu": jax.nn.silu, "relu": jax.nn.relu}
DTYPES = ("float32", "float64")
STD_TOL = 1e-8  # relative: a feature with std <= STD_TOL * (1 + |mean|) is constant, and gets scale 1


@dataclasses.dataclass(frozen=True)
class NetConfig:
  """Size and activation of one network; JSON through `to_dict` / `from_dict`."""

  in_dim: int
  out_dim: int
  hidden: int = 100  # neurons per hidden layer (paper: 100)
  layers: int = 10  # hidden layers (paper: 10); 0 gives an affine map
  activation: str = "tanh"  # one of ACTIVATIONS
  name: str = "mlp"
  dtype: str = "float64"  # weights and arithmetic; float64 needs jax_enable_x64

  def __post_init__(self):
    for f in ("in_dim", "out_dim", "hidden", "layers"):
      v = getattr(self, f)
      lo = 0 if f == "layers" else 1
      if not isinstance(v, int) or isinstance(v, bool) or v < lo:
        raise InputError(f"network config '{f}': expected an integer >= {lo}, got {v!r}")
    if self.activation not in ACTIVATIONS:
      raise InputError(f"network config 'activation': expected one of {sorted(ACTIVATIONS)}, got {self.activation!r}")
    if self.dtype not in DTYPES:
      raise InputError(f"network config 'dtype': expected one of {list(DTYPES)}, got {self.dtype!r}")
    if not isinstance(self.name, str):
      raise InputError(f"network config 'name': expected a string, got {self.name!r}")

  def to_dict(self) -> dict:
    return dataclasses.asdict(self)

  @classmethod
  def from_dict(cls, data: dict) -> "NetConfig":
    if not isinstance(data, dict):
      raise InputError(f"network config: expected a JSON object, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
      raise InputError(f"network config: unknown field '{unknown[0]}'")
    for f in ("in_dim", "out_dim"):
      if f not in data:
        raise InputError(f"network config: missing field '{f}'")
    return cls(**data)


class Stat(nnx.Variable):
  """A normalisation statistic: checkpointed with the weights, never trained."""


class MLP(nnx.Module):
  """y = out(act(... act(W1 (x - x_mean) / x_std + b1) ...)) * y_std + y_mean, x (..., in_dim) -> y (..., out_dim)."""

  def __init__(self, config: NetConfig, x_mean, x_std, y_mean, y_std, *, rngs: nnx.Rngs):
    if config.dtype == "float64" and not jax.config.jax_enable_x64:
      raise InputError(f"network '{config.name}': dtype float64 needs jax_enable_x64 (or set dtype to float32)")
    dt = jnp.dtype(config.dtype)
    self.config = config
    self.x_mean = Stat(_vector(x_mean, config.in_dim, "x_mean", dt))
    self.x_std = Stat(_vector(x_std, config.in_dim, "x_std", dt))
    self.y_mean = Stat(_vector(y_mean, config.out_dim, "y_mean", dt))
    self.y_std = Stat(_vector(y_std, config.out_dim, "y_std", dt))
    dims = [config.in_dim] + [config.hidden] * config.layers
    self.hidden = nnx.List([nnx.Linear(a, b, dtype=dt, param_dtype=dt, rngs=rngs)
                            for a, b in zip(dims[:-1], dims[1:])])
    self.out = nnx.Linear(dims[-1], config.out_dim, dtype=dt, param_dtype=dt, rngs=rngs)

  def normalised(self, x: jax.Array) -> jax.Array:
    """The output in normalised units, (y - y_mean) / y_std: what the training loss sees."""
    act = ACTIVATIONS[self.config.activation]
    h = (jnp.asarray(x) - self.x_mean[...]) / self.x_std[...]
    for layer in self.hidden:
      h = act(layer(h))
    return self.out(h)

  def __call__(self, x: jax.Array) -> jax.Array:
    return self.normalised(x) * self.y_std[...] + self.y_mean[...]


def _vector(v, n: int, what: str, dt) -> jax.Array:
  arr = np.asarray(v, dtype=np.float64)
  if arr.shape != (n,):
    raise InputError(f"normalisation '{what}': expected shape [{n}], got {list(arr.shape)}")
  if not np.all(np.isfinite(arr)):
    raise InputError(f"normalisation '{what}': must be finite")
  if what.endswith("std") and np.any(arr <= 0):
    raise InputError(f"normalisation '{what}': must be > 0, got {arr.tolist()!r}")
  return jnp.asarray(arr, dtype=dt)


def check_data(config: NetConfig, x, y) -> tuple[np.ndarray, np.ndarray]:
  """x (n, in_dim) and y (n, out_dim) as finite float64 arrays, or a one-line InputError."""
  x = np.asarray(x, dtype=np.float64)
  y = np.asarray(y, dtype=np.float64)
  if x.ndim != 2 or x.shape[1] != config.in_dim:
    raise InputError(f"network '{config.name}': inputs must have shape [n, {config.in_dim}], got {list(x.shape)}")
  if y.ndim != 2 or y.shape[1] != config.out_dim:
    raise InputError(f"network '{config.name}': targets must have shape [n, {config.out_dim}], got {list(y.shape)}")
  if x.shape[0] != y.shape[0]:
    raise InputError(f"network '{config.name}': {x.shape[0]} inputs but {y.shape[0]} targets")
  if x.shape[0] < 2:
    raise InputError(f"network '{config.name}': need at least 2 samples, got {x.shape[0]}")
  for what, a in (("inputs", x), ("targets", y)):
    bad = ~np.all(np.isfinite(a), axis=1)
    if np.any(bad):
      raise InputError(f"network '{config.name}': {what} row {int(np.argmax(bad))} is not finite")
  return x, y


def stats(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """Per-column mean and std (ddof 0) of a (n, d); a constant column gets std 1, so never inf."""
  mean = a.mean(axis=0)
  std = a.std(axis=0)
  return mean, np.where(std > STD_TOL * (1.0 + np.abs(mean)), std, 1.0)


def make(config: NetConfig, x, y, seed: int) -> MLP:
  """A freshly initialised network whose normalisation comes from data x (n, in_dim), y (n, out_dim)."""
  x, y = check_data(config, x, y)
  x_mean, x_std = stats(x)
  y_mean, y_std = stats(y)
  return MLP(config, x_mean, x_std, y_mean, y_std, rngs=nnx.Rngs(seed))


def abstract(config: NetConfig) -> MLP:
  """A network of the given config with shapes and dtypes only (no arrays), to restore a state into."""
  zi, zo = np.zeros(config.in_dim), np.zeros(config.out_dim)
  return nnx.eval_shape(lambda: MLP(config, zi, zi + 1.0, zo, zo + 1.0, rngs=nnx.Rngs(0)))


def split(model: MLP) -> tuple[Callable[[Any, Any, jax.Array], jax.Array], nnx.State, nnx.State]:
  """A functional view: `apply(params, rest, x)` is pure, for jit, scan and grad of a larger computation.

  params holds the `nnx.Param` weights (what to differentiate or optimise);
  rest the normalisation statistics. apply returns physical units, x (..., in_dim).
  """
  graphdef, params, rest = nnx.split(model, nnx.Param, ...)

  def apply(params, rest, x):
    return nnx.merge(graphdef, params, rest)(x)

  return apply, params, rest


def merge(model_or_graphdef, params, rest) -> MLP:
  """A network rebuilt from a graphdef (or a network of the same structure) and the two states of `split`."""
  graphdef = model_or_graphdef if isinstance(model_or_graphdef, nnx.GraphDef) else nnx.graphdef(model_or_graphdef)
  return nnx.merge(graphdef, params, rest)
