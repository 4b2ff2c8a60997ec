"""The error contract of the loaders: a bad input raises one exception whose message is
one line (naming the offending key or line and value)."""

import pytest


def one_line_error(error: type[Exception], call, *args) -> str:
    """The message of the ``error`` that ``call(*args)`` raises, checked to be one line."""
    with pytest.raises(error) as info:
        call(*args)
    msg = str(info.value)
    assert "\n" not in msg, msg
    return msg
