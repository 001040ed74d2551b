"""Argument parsing shared by every command: the parser class, number and list types.

- :class:`ArgumentParser` prints an error as *one* line naming the option the user typed
  (``brachium simulate: error: --gravity must be finite, got 'nan'``) and exits with status 2;
  it accepts negative numbers and lists that start with one as option values without ``=``
  (``--initial-angles-deg -10,90``, ``--gravity -9.81``, ``--exo-gain -1e3``).
- :func:`real` and :func:`integer` are ``type=`` callables that refuse NaN, infinities and
  values outside a range; :func:`real_list` parses a comma list (empty items refused).
- :func:`key_values` parses repeated ``KEY=VALUE`` options (``--hp``, ``--option``,
  ``--fixed``, ``--param``) into a dict, each value through a parser of its own.

The range checks here are the ones the user can see from the command line; library functions
check their own arguments again (with their own parameter names).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import NoReturn

from brachium.errors import BrachiumError, ParameterError

# a negative number, or a comma list whose first item is one (argparse's own matcher accepts
# only "-1" and "-.5" forms, so "-1e3" or "-1,2" would be taken for options)
_NEGATIVE_VALUE = re.compile(
    r"^-(\d|\.\d|inf|nan)[\w.+\-]*(,[\w.+\-]*)*$", re.IGNORECASE)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors that name the option, and negative values without ``=``.

    Sub-parsers made with ``add_subparsers().add_parser`` are of this class too.
    """

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message: str) -> NoReturn:
        """Print ``<prog>: error: <message>`` (one line) to stderr and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {option_message(message)}\n")


#: the help of ``--compiled`` (optimise-trajectory, compare, sweep)
COMPILED_HELP = ("solve the OCPs with the NLP's functions (objective, constraints, their "
                 "derivatives) as compiled C, cached on disk by the problem's content: the first "
                 "solve of a problem compiles for seconds, later ones (any process) load it in "
                 "milliseconds; the same iterations and objective. Without a C compiler ($CC, "
                 "cc, gcc, clang on PATH): CasADi's virtual machine, with a warning")


def option_message(message: str) -> str:
    """argparse's ``argument --x: <text>`` as ``--x <text>`` when ``<text>`` is ours, on one
    line."""
    match = re.match(r"argument ([^:]+): (must .*)$", message, re.DOTALL)
    if match:
        names = match.group(1).split("/")
        message = f"{names[-1]} {match.group(2)}"
    return " ".join(message.split())


def _fmt(value: float) -> str:
    return f"{value:g}"


def _check(value: float, text: str, low: float | None, high: float | None, low_open: bool,
           high_open: bool, unit: str) -> None:
    suffix = f" [{unit}]" if unit else ""
    if low is not None and (value < low or (low_open and value == low)):
        bound = f"> {_fmt(low)}" if low_open else f">= {_fmt(low)}"
        if high is not None:
            bound = (f"in ({_fmt(low)}, {_fmt(high)}]" if low_open
                     else f"in [{_fmt(low)}, {_fmt(high)}]")
        raise argparse.ArgumentTypeError(f"must be {bound}{suffix}, got {text!r}")
    if high is not None and (value > high or (high_open and value == high)):
        bound = f"< {_fmt(high)}" if high_open else f"<= {_fmt(high)}"
        if low is not None:
            lo = "(" if low_open else "["
            bound = f"in {lo}{_fmt(low)}, {_fmt(high)}]"
        raise argparse.ArgumentTypeError(f"must be {bound}{suffix}, got {text!r}")


def _parse_real(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def real(low: float | None = None, high: float | None = None, *, low_open: bool = False,
         high_open: bool = False, unit: str = "") -> Callable[[str], float]:
    """A ``type=`` for a finite float in ``[low, high]`` (``low_open``: ``> low``).

    The message names the range and unit: ``must be > 0 [s], got '0'``.
    """

    def parse(text: str) -> float:
        value = _parse_real(text)
        _check(value, text, low, high, low_open, high_open, unit)
        return value

    parse.__name__ = "number"
    return parse


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """A ``type=`` for an integer in ``[low, high]``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        _check(value, text, low, high, False, False, "")
        return value

    parse.__name__ = "integer"
    return parse


def real_list(count: int | Sequence[int] | None = None, low: float | None = None,
              high: float | None = None, *, low_open: bool = False,
              unit: str = "") -> Callable[[str], tuple[float, ...]]:
    """A ``type=`` for comma-separated finite numbers, each in ``[low, high]``.

    Empty items (``1,,2``, a trailing comma) are refused; ``count`` fixes the number of items
    (an int or the accepted ints).
    """
    counts = (count,) if isinstance(count, int) else tuple(count) if count else ()

    def parse(text: str) -> tuple[float, ...]:
        items = text.split(",")
        for k, item in enumerate(items, start=1):
            if not item.strip():
                raise argparse.ArgumentTypeError(
                    f"must be comma-separated numbers, got {text!r} (item {k} is empty)")
        values = []
        for item in items:
            try:
                value = _parse_real(item.strip())
                _check(value, item.strip(), low, high, low_open, False, unit)
            except argparse.ArgumentTypeError as exc:
                raise argparse.ArgumentTypeError(f"{exc} (in {text!r})") from None
            values.append(value)
        if counts and len(values) not in counts:
            need = " or ".join(str(c) for c in counts)
            raise argparse.ArgumentTypeError(
                f"must be {need} comma-separated numbers, got {len(values)} in {text!r}")
        return tuple(values)

    parse.__name__ = "list"
    return parse


def integer_list(low: int, high: int) -> Callable[[str], tuple[int, ...]]:
    """A ``type=`` for a list of distinct integers in ``[low, high]``: ``0-4`` (a range, both
    ends included), ``0,2,7`` or a mix (``0-2,9``); empty items, a range whose end is below
    its start and repeated values are refused."""

    def parse(text: str) -> tuple[int, ...]:
        values: list[int] = []
        for k, item in enumerate(text.split(","), start=1):
            item = item.strip()
            first, dash, last = item.partition("-")
            try:
                ends = [int(first), int(last)] if dash else [int(item)]
            except ValueError:
                raise argparse.ArgumentTypeError(
                    f"must be integers or ranges like 0-4, separated by commas, got {text!r} "
                    f"(item {k}: {item!r})") from None
            for value in ends:
                _check(value, str(value), low, high, False, False, "")
            if ends[-1] < ends[0]:
                raise argparse.ArgumentTypeError(
                    f"must have ranges from low to high, got {item!r} in {text!r}")
            values.extend(range(ends[0], ends[-1] + 1))
        if len(set(values)) != len(values):
            raise argparse.ArgumentTypeError(f"must not repeat a value, got {text!r}")
        return tuple(values)

    parse.__name__ = "list"
    return parse


def key_values(items: Sequence[str] | None, option: str,
               parse: Callable[[str], object] = str) -> dict[str, object]:
    """``["KEY=VALUE", ...]`` (from a repeatable option) as a dict, each value through
    ``parse`` (a ``type=`` callable: :func:`real`, :func:`real_list`, a YAML reader, ...).

    Raises :class:`~brachium.errors.ParameterError` naming ``option`` and the item for a
    missing ``=``, an empty key, a key given twice, or a value ``parse`` refuses
    (``argparse.ArgumentTypeError``, ``ValueError`` or a BrachiumError).
    """
    out: dict[str, object] = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError(f"{option} must look like KEY=VALUE, got {item!r}")
        if key in out:
            raise ParameterError(f"{option} {key} is given twice ({item!r})")
        try:
            out[key] = parse(text.strip())
        except (argparse.ArgumentTypeError, ValueError, BrachiumError) as exc:
            message = str(exc)
            raise ParameterError(f"{option} {key} {message}" if message.startswith("must")
                                 else f"{option} {key}: {message}") from None
    return out


@contextlib.contextmanager
def naming(option: str) -> Iterator[None]:
    """Prefix ``option`` to the message of a :class:`~brachium.errors.BrachiumError` raised
    inside (unless it already names it), so a library error names what the user typed."""
    try:
        yield
    except BrachiumError as exc:
        if option in str(exc):
            raise
        raise type(exc)(f"{option}: {exc}") from None


def fail(parser_prog: str, message: str) -> int:
    """Print a one-line error like the parser's and return exit status 2."""
    print(f"{parser_prog}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 2
