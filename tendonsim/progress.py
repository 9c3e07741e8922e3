"""Progress reporting for long library calls, without printing: the caller passes a bar factory or None.

A factory is called as factory(total=..., desc=..., unit=...) and returns an object with update(n),
set_postfix(**fields) and close() (`tqdm.tqdm` is one); None reports nothing.
"""


class NullBar:
  """A bar that reports nothing."""

  def update(self, n: int = 1) -> None:
    pass

  def set_postfix(self, **fields) -> None:
    pass

  def close(self) -> None:
    pass


def bar(factory, **kw):
  """factory(**kw), or a `NullBar` when factory is None."""
  return NullBar() if factory is None else factory(**kw)
