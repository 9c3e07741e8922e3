"""The error type for bad user input (parameters, logs, configs)."""


class InputError(ValueError):
  """Bad input from a user: the message is one line naming the field and value.

  The command line prints `error: <message>` and exits with status 2 instead of
  a traceback.
  """
