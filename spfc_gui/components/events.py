"""A tiny observer pattern for the app's models (no Qt): :class:`Event` and :class:`EventedList`.

A model owns one :class:`Event` per kind of change; widgets ``connect`` a callback and the
model ``emit``\\ s after its state changed, so a callback always sees the new state. Callbacks
run synchronously in the emitting thread: the models are changed from the GUI thread only.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator, MutableSequence
from contextlib import contextmanager
from typing import Any, Generic, TypeVar, overload

log = logging.getLogger(__name__)

T = TypeVar("T")

Callback = Callable[..., Any]


class Event:
    """A named notification with any number of callbacks.

    Parameters
    ----------
    name : str
        For messages and ``repr`` (e.g. ``"problem.full_changed"``).

    Examples
    --------
    >>> changed = Event("changed")
    >>> seen = []
    >>> changed.connect(seen.append)
    >>> changed.emit(3)
    >>> seen
    [3]
    """

    def __init__(self, name: str = "event") -> None:
        self.name = name
        self._callbacks: list[Callback] = []
        self._blocked = 0

    def __repr__(self) -> str:
        return f"Event({self.name!r}, {len(self._callbacks)} callbacks)"

    def __len__(self) -> int:
        return len(self._callbacks)

    def connect(self, callback: Callback) -> Callback:
        """Call ``callback(*args)`` on every :meth:`emit` (once, however often connected)."""
        if not callable(callback):
            raise TypeError(f"{self.name}: expected a callable, got {type(callback).__name__}")
        if callback not in self._callbacks:
            self._callbacks.append(callback)
        return callback

    def disconnect(self, callback: Callback | None = None) -> None:
        """Stop calling ``callback`` (every callback when ``None``); unknown ones are ignored."""
        if callback is None:
            self._callbacks.clear()
        elif callback in self._callbacks:
            self._callbacks.remove(callback)

    def emit(self, *args: Any) -> None:
        """Call every callback with ``args``, in connection order (none while blocked)."""
        if self._blocked:
            return
        for callback in list(self._callbacks):  # a callback may disconnect itself
            callback(*args)

    @contextmanager
    def blocked(self) -> Iterator[None]:
        """Within the block, :meth:`emit` calls nobody."""
        self._blocked += 1
        try:
            yield
        finally:
            self._blocked -= 1


class EventedList(MutableSequence[T], Generic[T]):
    """A list that tells its observers about each change.

    Events
    ------
    inserted(index, item)
    removed(index, item)
    replaced(index, old, new)
    reset(items)
        After :meth:`set_items` (``items`` a list copy).
    changed()
        After any of the above.

    Parameters
    ----------
    items : iterable, optional
    name : str
        Prefix of the events' names.
    """

    def __init__(self, items: Iterable[T] = (), name: str = "list") -> None:
        self._items: list[T] = list(items)
        self.inserted = Event(f"{name}.inserted")
        self.removed = Event(f"{name}.removed")
        self.replaced = Event(f"{name}.replaced")
        self.reset = Event(f"{name}.reset")
        self.changed = Event(f"{name}.changed")

    def __repr__(self) -> str:
        return f"EventedList({self._items!r})"

    def __len__(self) -> int:
        return len(self._items)

    @overload
    def __getitem__(self, index: int) -> T: ...

    @overload
    def __getitem__(self, index: slice) -> list[T]: ...

    def __getitem__(self, index):
        return self._items[index]

    def __setitem__(self, index, value) -> None:
        if isinstance(index, slice):
            raise TypeError("EventedList: assign one item at a time, or use set_items")
        i = range(len(self._items))[index]  # IndexError like a list
        old, self._items[i] = self._items[i], value
        self.replaced.emit(i, old, value)
        self.changed.emit()

    def __delitem__(self, index) -> None:
        if isinstance(index, slice):
            for i in sorted(range(len(self._items))[index], reverse=True):
                del self[i]
            return
        i = range(len(self._items))[index]
        item = self._items.pop(i)
        self.removed.emit(i, item)
        self.changed.emit()

    def insert(self, index: int, value: T) -> None:
        """Insert ``value`` before ``index`` (as ``list.insert``)."""
        i = min(max(index if index >= 0 else len(self._items) + index, 0), len(self._items))
        self._items.insert(i, value)
        self.inserted.emit(i, value)
        self.changed.emit()

    def set_items(self, items: Iterable[T]) -> None:
        """Replace every item at once (one ``reset`` instead of many removes and inserts)."""
        self._items = list(items)
        self.reset.emit(list(self._items))
        self.changed.emit()

    def __eq__(self, other: object) -> bool:
        if isinstance(other, EventedList):
            return self._items == other._items
        return isinstance(other, list) and self._items == other

    __hash__ = None  # type: ignore[assignment]
