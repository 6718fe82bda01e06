"""``env.spec`` of the environments of :func:`rkhs.make` / :func:`rkhs.make_vec`: Gymnasium 1.x's
``EnvSpec`` fields as attributes, and the description ``rkhs env info`` prints as items.

Attributes (Gymnasium's ``gymnasium.envs.registration.EnvSpec``)::

    spec.id                  "rkhs/CartPole-v1" (namespace "rkhs", name "CartPole", version 1)
    spec.max_episode_steps   the time limit in force (500), None for none
    spec.reward_threshold    Gymnasium's "solved" return (475.0), None for none
    spec.kwargs              the keywords given to make (options and render_mode):
                             rkhs.make(spec.id, **spec.kwargs) builds the same environment
    spec.nondeterministic, spec.order_enforce, spec.disable_env_checker, spec.entry_point,
    spec.additional_wrappers, spec.vector_entry_point, spec.namespace, spec.name, spec.version

Items (a read-only mapping, as ``env.spec`` was a dict before): the keys of
``envs::EnvSpecJson`` (``spec["state_names"]``, ``spec["parameters"]``, ``spec["max_episode_steps"]``
with 0 for none, ...); ``dict(spec)`` is that dict. ``spec.to_json()`` is Gymnasium's JSON of the
attributes; ``pickle`` and ``copy.deepcopy`` work on it.
"""
from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Mapping
from typing import Any

# Gymnasium's id grammar: [namespace/](name)[-v(version)].
_ID = re.compile(r"^(?:(?P<namespace>[\w:.-]+)/)?(?P<name>[\w:.-]+?)(?:-v(?P<version>\d+))?$")

_GYMNASIUM_FIELDS = ("id", "entry_point", "reward_threshold", "nondeterministic",
                     "max_episode_steps", "order_enforce", "disable_env_checker", "kwargs",
                     "additional_wrappers", "vector_entry_point")


@dataclasses.dataclass(eq=True, repr=False)
class EnvSpec(Mapping):
    """Gymnasium's EnvSpec of an rkhs environment (attributes) over the `rkhs env info`
    description (items)."""

    id: str
    entry_point: str | None = "rkhs:make"
    reward_threshold: float | None = None
    nondeterministic: bool = False
    max_episode_steps: int | None = None
    order_enforce: bool = True
    disable_env_checker: bool = False
    kwargs: dict = dataclasses.field(default_factory=dict)
    additional_wrappers: tuple = ()
    vector_entry_point: str | None = "rkhs:make_vec"
    info: dict = dataclasses.field(default_factory=dict)  # envs::EnvSpecJson's dict
    namespace: str | None = dataclasses.field(init=False, default=None)
    name: str = dataclasses.field(init=False, default="")
    version: int | None = dataclasses.field(init=False, default=None)

    def __post_init__(self) -> None:
        m = _ID.match(self.id)
        if m is None:
            raise ValueError(f"EnvSpec: id {self.id!r} is not of the form [namespace/]name[-vN]")
        self.namespace = m.group("namespace")
        self.name = m.group("name")
        self.version = int(m.group("version")) if m.group("version") is not None else None

    # The mapping: the description `rkhs env info` prints (read-only).
    def __getitem__(self, key: str) -> Any:
        return self.info[key]

    def __iter__(self):
        return iter(self.info)

    def __len__(self) -> int:
        return len(self.info)

    __hash__ = None  # mutable, as Gymnasium's dataclass

    def make(self, **kwargs: Any):
        """rkhs.make(self.id, **self.kwargs, **kwargs) (Gymnasium's EnvSpec.make)."""
        from . import _rkhs
        return _rkhs.make(self.id, **{**self.kwargs, **kwargs})

    def to_json(self) -> str:
        """Gymnasium's EnvSpec.to_json: its fields as a JSON object."""
        d = {k: getattr(self, k) for k in _GYMNASIUM_FIELDS}
        d["additional_wrappers"] = list(d["additional_wrappers"])
        return json.dumps(d)

    def __repr__(self) -> str:
        return (f"EnvSpec(id={self.id!r}, max_episode_steps={self.max_episode_steps!r}, "
                f"reward_threshold={self.reward_threshold!r}, kwargs={self.kwargs!r}, "
                f"backend={self.info.get('backend')!r})")

    def pprint(self, disable_print: bool = False) -> str | None:
        """The id and the fields that differ from their defaults, one per line (Gymnasium's
        EnvSpec.pprint, shortened)."""
        lines = [f"id={self.id}", f"reward_threshold={self.reward_threshold}",
                 f"max_episode_steps={self.max_episode_steps}", f"kwargs={self.kwargs}"]
        text = "\n".join(lines)
        if disable_print:
            return text
        print(text)
        return None
