"""Messages, ports and links: how blocks exchange timed transactions.

- A message is a small frozen dataclass (declare it with `@message`); its ``size_bytes``
  (class attribute or field) sets how long it occupies a link.
- A block owns `OutPort`s and `InPort`s; a `Link` joins one out-port to one in-port (several
  links may feed one in-port). ``yield out.send(msg)`` returns once the link has accepted the
  message; ``msg = yield inp.recv()`` returns the next arrived message.
- Timing: a message of S bytes on a link of width W bytes/cycle enters the link for
  ceil(S / W) cycles (serialisation, one message after another), and arrives `latency_cycles`
  after it has finished entering. A link holds at most `capacity` messages (queued to enter,
  entering, in flight, or arrived but not yet received); a sender finding it full waits until
  the receiver takes a message (credit-based flow control with instant credit return).
- `RequestTracker`: a request registered as outstanding must be answered exactly once.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import MISSING, dataclass, fields
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, dataclass_transform

import simpy
from simpy.events import Event, Timeout

from streamray_des.kernel.model_errors import (
    DoubleAnswerError,
    MessageTypeError,
    UnansweredRequestError,
    UnconnectedPortError,
    WiringError,
)

if TYPE_CHECKING:
    from streamray_des.kernel.stats import StatsScope

T = TypeVar("T")


# --------------------------------------------------------------------------- messages
class Message:
    """Base of all messages: frozen dataclasses with a short ``str``.

    ``size_bytes`` is the number of bytes the message occupies on a link (default 8: one
    address or one 64-bit word); override it as a field (``size_bytes: int = 64``, per message)
    or as a plain, unannotated class attribute (``size_bytes = 64``, for every message of a type).
    """

    __slots__ = ()
    size_bytes: int = 8

    def __str__(self) -> str:
        values = ",".join(str(getattr(self, f.name)) for f in fields(self))  # type: ignore[arg-type]
        return f"{type(self).__name__}({values})"


@dataclass_transform(frozen_default=True)
def message(cls: type[T]) -> type[T]:
    """Class decorator: a frozen, slotted dataclass message (subclass `Message`), with the
    faster `__init__` of `_slot_setting_init` where its fields allow."""
    if not issubclass(cls, Message):
        raise TypeError(
            f"message class {cls.__name__} must subclass streamray_des.kernel.link.Message"
        )
    made = dataclass(frozen=True, slots=True)(cls)
    init = _slot_setting_init(made)
    if init is not None:
        setattr(made, "__init__", init)  # noqa: B010 (a generated method)
    return made


def _slot_setting_init(cls: type) -> Callable[..., None] | None:
    """An `__init__` for frozen, slotted dataclass `cls` that sets each field through its slot
    descriptor (a frozen dataclass's own calls ``object.__setattr__`` per field, about twice
    as slow: messages are made by the million). None (keep the dataclass's) if a field has a
    default factory, is keyword-only or not in `__init__`, or `cls` has a `__post_init__`."""
    if hasattr(cls, "__post_init__"):
        return None
    names, defaults = [], {}
    for f in fields(cls):
        if not f.init or f.kw_only or f.default_factory is not MISSING:
            return None
        names.append(f.name)
        if f.default is not MISSING:
            defaults[f.name] = f.default
    scope: dict[str, Any] = {f"_set_{n}": getattr(cls, n).__set__ for n in names}
    scope.update({f"_default_{n}": value for n, value in defaults.items()})
    params = ", ".join(f"{n}=_default_{n}" if n in defaults else n for n in names)
    body = "".join(f"\n    _set_{n}(self, {n})" for n in names) or "\n    pass"
    exec(f"def __init__(self, {params}):{body}", scope)
    init = scope["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__annotations__ = dict(vars(cls)["__init__"].__annotations__)
    return init


def _processed_event(env: simpy.Environment, value: Any) -> Event:
    """An event that has already succeeded *and been processed*: yielding it resumes at once.

    SimPy resumes a process immediately, without a trip through the event queue, when the
    yielded event's callbacks are None. This halves the events per message on a free link.
    """
    event = Event(env)
    event._ok = True
    event._value = value
    event.callbacks = None  # type: ignore[assignment]
    return event


class PortOwner(Protocol):
    """What a port needs of its block: a name for errors and the simulation environment."""

    full_name: str
    env: simpy.Environment


# --------------------------------------------------------------------------- ports
class OutPort:
    """A block's sending port; connected to exactly one `Link`."""

    __slots__ = ("link", "message_type", "name", "owner")

    def __init__(self, owner: PortOwner, name: str, message_type: type | None = None) -> None:
        self.owner = owner
        self.name = name
        self.message_type = message_type
        self.link: Link | None = None

    @property
    def full_name(self) -> str:
        return f"{self.owner.full_name}.{self.name}"

    @property
    def connected(self) -> bool:
        return self.link is not None

    def send(self, msg: Any) -> Event:
        """Offer `msg` to the link; ``yield`` the result to wait until the link accepts it."""
        link = self.link
        if link is None:
            raise UnconnectedPortError(
                f"block '{self.owner.full_name}' sent {msg} on out-port '{self.name}', "
                "which is not connected to any link"
            )
        if self.message_type is not None and not isinstance(msg, self.message_type):
            raise MessageTypeError(
                f"block '{self.owner.full_name}' sent {type(msg).__name__} {msg} on out-port "
                f"'{self.name}', which carries {self.message_type.__name__}"
            )
        return link._offer(msg)

    def can_send(self) -> bool:
        """True if a `send` now would be accepted at once (the link has a free slot)."""
        link = self.link
        if link is None:
            raise UnconnectedPortError(
                f"block '{self.owner.full_name}': out-port '{self.name}' is not connected"
            )
        return link.occupancy < link.capacity

    def space(self) -> Event:
        """An event that fires once a `send` would be accepted at once (without sending).

        For blocks that choose what to send only when the link can take it (schedulers).
        """
        link = self.link
        if link is None:
            raise UnconnectedPortError(
                f"block '{self.owner.full_name}': out-port '{self.name}' is not connected"
            )
        if link.occupancy < link.capacity:
            return link._ready
        if link._space_watch is None:
            link._space_watch = Event(link.env)
        return link._space_watch

    def __repr__(self) -> str:
        return f"OutPort({self.full_name})"


class InPort:
    """A block's receiving port; fed by one or more `Link`s, in arrival order."""

    __slots__ = ("_arrived", "_getters", "_watch", "links", "message_type", "name", "owner")

    def __init__(self, owner: PortOwner, name: str, message_type: type | None = None) -> None:
        self.owner = owner
        self.name = name
        self.message_type = message_type
        self.links: list[Link] = []
        self._arrived: deque[tuple[Any, Link]] = deque()
        self._getters: deque[Event] = deque()
        self._watch: Event | None = None

    @property
    def full_name(self) -> str:
        return f"{self.owner.full_name}.{self.name}"

    @property
    def connected(self) -> bool:
        return bool(self.links)

    def recv(self) -> Event:
        """The next arrived message; ``msg = yield port.recv()`` waits for one if none is here."""
        if self._arrived:
            msg, link = self._arrived.popleft()
            link._release()
            return _processed_event(self.owner.env, msg)
        if not self.links:
            raise UnconnectedPortError(
                f"block '{self.owner.full_name}' waits on in-port '{self.name}', "
                "which is not connected to any link"
            )
        getter = Event(self.owner.env)
        self._getters.append(getter)
        return getter

    def try_recv(self) -> Any | None:
        """The next arrived message, or None at once if nothing has arrived."""
        if not self._arrived:
            return None
        msg, link = self._arrived.popleft()
        link._release()
        return msg

    def arrival(self) -> Event:
        """An event that fires once a message is waiting here, *without* taking it.

        For waiting on several ports at once: ``yield env.any_of([a.arrival(), b.arrival()])``
        then `try_recv` the port(s) with `pending` messages. (Yielding ``any_of`` over
        `recv` events would lose the message of the getter that did not win.)
        """
        if self._arrived:
            return _processed_event(self.owner.env, None)
        if not self.links:
            raise UnconnectedPortError(
                f"block '{self.owner.full_name}' waits on in-port '{self.name}', "
                "which is not connected to any link"
            )
        if self._watch is None:
            self._watch = Event(self.owner.env)
        return self._watch

    @property
    def pending(self) -> int:
        """Messages that have arrived and wait to be received."""
        return len(self._arrived)

    def peek(self) -> list[Any]:
        """The arrived, not yet received messages, oldest first (for schedulers that look ahead)."""
        return [msg for msg, _link in self._arrived]

    def _arrive(self, msg: Any, link: Link) -> None:
        if self._getters:
            link._release()
            self._getters.popleft().succeed(msg)
        else:
            self._arrived.append((msg, link))
            watch = self._watch
            if watch is not None:
                self._watch = None
                watch.succeed()

    def __repr__(self) -> str:
        return f"InPort({self.full_name})"


# --------------------------------------------------------------------------- link
class Link:
    """A wire between an out-port and an in-port, with latency, width and bounded capacity.

    latency_cycles: cycles from the end of serialisation to arrival (pipeline registers).
    width_bytes_per_cycle: bytes entering per cycle; a message of S bytes occupies the link
        for ceil(S / width) cycles. None means an ideal wire (no serialisation).
    capacity: most messages held at once (queued, entering, in flight, or arrived but not
        received). None means latency_cycles + 1, just enough for one message a cycle to
        stream at full rate when the receiver keeps up.
    """

    __slots__ = (
        "_blocked",
        "_deliver_cb",
        "_free_at",
        "_ready",
        "_space_watch",
        "blocked_sends",
        "bytes",
        "capacity",
        "depth_history",
        "dst",
        "env",
        "latency_cycles",
        "messages",
        "name",
        "occupancy",
        "serialisation_cycles",
        "src",
        "width_bytes_per_cycle",
    )

    def __init__(
        self,
        env: simpy.Environment,
        latency_cycles: int,
        width_bytes_per_cycle: int | None = None,
        capacity: int | None = None,
        name: str | None = None,
    ) -> None:
        if not isinstance(latency_cycles, int) or latency_cycles < 0:
            raise WiringError(f"link latency must be whole cycles >= 0, got {latency_cycles!r}")
        if width_bytes_per_cycle is not None and (
            not isinstance(width_bytes_per_cycle, int) or width_bytes_per_cycle <= 0
        ):
            raise WiringError(
                f"link width must be a whole number of bytes per cycle > 0 (or None), "
                f"got {width_bytes_per_cycle!r}"
            )
        if capacity is None:
            capacity = latency_cycles + 1
        if not isinstance(capacity, int) or capacity < 1:
            raise WiringError(f"link capacity must be whole messages >= 1, got {capacity!r}")
        self.env = env
        self.latency_cycles = latency_cycles
        self.width_bytes_per_cycle = width_bytes_per_cycle
        self.capacity = capacity
        self.name = name
        self.src: OutPort | None = None
        self.dst: InPort | None = None
        self.occupancy = 0  # messages held (see capacity)
        #: (cycle, messages held + senders waiting) at every change, when recording (the
        #: queue-depth track of timelines); None: not recorded
        self.depth_history: list[tuple[int, int]] | None = None
        self._free_at: int | float = 0  # first cycle at which the next message may start entering
        self._blocked: deque[tuple[Event, Any]] = deque()
        self._ready = _processed_event(env, None)
        self._space_watch: Event | None = None
        self._deliver_cb: Callable[[Event], None] = self._deliver
        # statistics, kept as plain ints (exported through probes by `register_stats`)
        self.messages = 0
        self.bytes = 0
        self.serialisation_cycles = 0
        self.blocked_sends = 0

    def connect(self, src: OutPort, dst: InPort) -> Link:
        """Join `src` to `dst` (each port end once; an in-port may take several links)."""
        if self.src is not None:
            raise WiringError(f"link {self.name or ''} is already connected")
        if src.link is not None:
            raise WiringError(f"out-port '{src.full_name}' is already connected")
        if (
            src.message_type is not None
            and dst.message_type is not None
            and not issubclass(src.message_type, dst.message_type)
        ):
            raise WiringError(
                f"out-port '{src.full_name}' sends {src.message_type.__name__} but in-port "
                f"'{dst.full_name}' takes {dst.message_type.__name__}"
            )
        self.src = src
        self.dst = dst
        src.link = self
        dst.links.append(self)
        if self.name is None:
            self.name = f"{src.full_name}->{dst.full_name}"
        return self

    def register_stats(self, stats: StatsScope) -> None:
        """Export this link's counts (messages, bytes, busy and blocked) under `stats`."""
        stats.probe("messages", "messages", "messages accepted by the link", lambda: self.messages)
        stats.probe("bytes", "bytes", "bytes accepted by the link", lambda: self.bytes)
        stats.probe(
            "busy_cycles",
            "cycles",
            "cycles the link spent serialising messages (width occupancy)",
            lambda: self.serialisation_cycles,
        )
        stats.probe(
            "blocked_sends",
            "messages",
            "sends that found the link full and waited (back-pressure)",
            lambda: self.blocked_sends,
        )

    # -- data path (hot) -------------------------------------------------------
    def _offer(self, msg: Any) -> Event:
        if self.occupancy < self.capacity:
            self.occupancy += 1
            self._launch(msg)
            if self.depth_history is not None:
                self._record_depth()
            return self._ready
        self.blocked_sends += 1
        event = Event(self.env)
        self._blocked.append((event, msg))
        if self.depth_history is not None:
            self._record_depth()
        return event

    def _record_depth(self) -> None:
        history = self.depth_history
        assert history is not None
        now, depth = int(self.env._now), self.occupancy + len(self._blocked)
        if history and history[-1][0] == now:
            history[-1] = (now, depth)
        else:
            history.append((now, depth))

    def _launch(self, msg: Any) -> None:
        env = self.env
        now = env._now
        size = msg.size_bytes
        width = self.width_bytes_per_cycle
        enter = 0 if width is None else -(-size // width)
        start = self._free_at if self._free_at > now else now
        self._free_at = start + enter
        self.messages += 1
        self.bytes += size
        self.serialisation_cycles += enter
        arrival = Timeout(env, start + enter + self.latency_cycles - now, msg)
        arrival.callbacks.append(self._deliver_cb)

    def _deliver(self, event: Event) -> None:
        self.dst._arrive(event._value, self)  # type: ignore[union-attr]

    def _release(self) -> None:
        """The receiver took a message: free its slot and admit the oldest blocked sender."""
        self.occupancy -= 1
        if self._blocked:
            event, msg = self._blocked.popleft()
            self.occupancy += 1
            self._launch(msg)
            event.succeed()
        elif self._space_watch is not None:
            watch = self._space_watch
            self._space_watch = None
            watch.succeed()
        if self.depth_history is not None:
            self._record_depth()

    def __repr__(self) -> str:
        return (
            f"Link({self.name}, latency={self.latency_cycles}, width={self.width_bytes_per_cycle}, "
            f"capacity={self.capacity})"
        )


def connect(
    src: OutPort,
    dst: InPort,
    *,
    latency_cycles: int,
    width_bytes_per_cycle: int | None = None,
    capacity: int | None = None,
    name: str | None = None,
) -> Link:
    """Create a `Link` and join `src` to `dst` with it (the builder's one-liner)."""
    link = Link(src.owner.env, latency_cycles, width_bytes_per_cycle, capacity, name)
    return link.connect(src, dst)


# --------------------------------------------------------------------------- requests
class RequestTracker:
    """Outstanding requests of one block, by tag; each must be answered exactly once.

    ``register(request)`` when a request is issued (or accepted), ``answer(tag)`` when its
    response is produced (or received); `check_all_answered` at the end of simulation.
    The tag is ``request.tag`` unless given explicitly; it must be hashable and unique
    among the outstanding requests (it may be reused once answered).
    """

    __slots__ = ("_outstanding", "answered", "block_name", "name", "registered")

    def __init__(self, block_name: str, name: str = "requests") -> None:
        self.block_name = block_name
        self.name = name
        self._outstanding: dict[Any, Any] = {}
        self.registered = 0
        self.answered = 0

    def register(self, request: Any, tag: Any = None) -> Any:
        """Mark `request` outstanding under `tag` (default ``request.tag``); returns the tag."""
        key = request.tag if tag is None else tag
        if key in self._outstanding:
            raise DoubleAnswerError(
                f"block '{self.block_name}' ({self.name}): request {request} reuses tag {key!r} "
                f"of outstanding request {self._outstanding[key]}"
            )
        self._outstanding[key] = request
        self.registered += 1
        return key

    def answer(self, tag: Any) -> Any:
        """Mark the request with `tag` answered and return it; raises if it is not outstanding."""
        try:
            request = self._outstanding.pop(tag)
        except KeyError:
            raise DoubleAnswerError(
                f"block '{self.block_name}' ({self.name}): response for tag {tag!r} matches no "
                "outstanding request (answered twice, or never registered)"
            ) from None
        self.answered += 1
        return request

    def __len__(self) -> int:
        return len(self._outstanding)

    def outstanding(self) -> list[Any]:
        """The unanswered requests, oldest first."""
        return list(self._outstanding.values())

    def check_all_answered(self) -> None:
        """Raise `UnansweredRequestError` naming the block and the requests still outstanding."""
        if self._outstanding:
            pending = list(self._outstanding.values())
            shown = ", ".join(str(request) for request in pending[:5])
            more = f" and {len(pending) - 5} more" if len(pending) > 5 else ""
            raise UnansweredRequestError(
                f"block '{self.block_name}' ({self.name}): {len(pending)} request(s) never "
                f"answered: {shown}{more}"
            )
