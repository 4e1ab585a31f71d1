"""The supervisor's fleet processes: several table rows served by one child.

In the fleet layout (``brooks up --layout fleet``) each per-robot row (``follow.r3``,
``arbiter.r3``, ``mapper.r3``) keeps its name, state and restart count in the table, but the
process behind it is its group's ``brooks fleet ...`` child (``table.fleet_group``), shared
with the other robots' rows of that role. The supervisor tells the child which robots to serve
through a units file (``brooks.fleet``), ``<log_dir>/<group>.units.json``, rewritten whenever a
member row starts, stops or restarts; the child reconciles within 0.1 s. So ``brooks kill
follow.r3`` drops r3's unit only (its tokens go: the arbiter sees follow gone for r3 exactly as
when a one-robot process dies) and every other robot drives on. A crash of the child is a crash
of each running member: they back off and come back together with a new child. A row that no
longer fits its group (started with other ``--param``) runs as its own one-robot process.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from brooks.fleet import write_units
from brooks.launch.table import check_name, fleet_args, fleet_unit
from brooks.procs import Child

log = logging.getLogger("brooks.supervisor")


@dataclass
class Group:
    """One fleet process: its arguments, its child, its units file."""

    name: str
    args: tuple[str, ...]
    units_path: Path
    child: Child | None = None


class Groups:
    """The supervisor's fleet processes, keyed by group name (``ServiceSpec.group``)."""

    def __init__(self, sup):
        self.sup = sup
        self.groups: dict[str, Group] = {}

    def of(self, slot) -> Group | None:
        """The group that serves ``slot``'s row, or None (its own process)."""
        spec = slot.spec
        if not spec.group:
            return None
        args = fleet_args(spec)
        group = self.groups.get(spec.group)
        if group is None:
            name = check_name(spec.group, "service name")
            path = self.sup.log_dir / f"{name}.units.json"
            group = self.groups[spec.group] = Group(name, args, path)
        return group if group.args == args else None

    def members(self, group: Group) -> list:
        """The slots whose rows this group serves."""
        return [s for s in self.sup.slots.values() if self.of(s) is group]

    def write(self, group: Group) -> None:
        """The units file: one unit per running member (its restarts are the unit's gen)."""
        units = []
        for slot in self.members(group):
            if slot.state == "running":
                store = str(self.sup.store_path(slot.spec)) if slot.spec.kind == "mapper" else ""
                units.append(fleet_unit(slot.spec, slot.restarts, store))
        self.sup.log_dir.mkdir(parents=True, exist_ok=True)
        write_units(group.units_path, units)

    def spawn(self, slot) -> bool:
        """Serve ``slot`` from its group (the child started if it is not running, reviving
        members that wait to restart); False: the row runs as its own process."""
        group = self.of(slot)
        if group is None:
            return False
        slot.state = "running"
        if group.child is None or not group.child.alive():
            for other in self.members(group):
                if other is not slot and other.state == "backoff":  # the crash took them too
                    other.state, other.restarts = "running", other.restarts + 1
            self.write(group)
            args = [*group.args, "--units", str(group.units_path), *self.sup.bus_cfg.to_args()]
            group.child = Child(group.name, args, self.sup.log_dir / f"{group.name}.log")
            log.info("started %s (pid %d)", group.name, group.child.pid)
            for other in self.members(group):
                if other.state == "running":
                    other.child = group.child
        else:
            slot.child = group.child
            self.write(group)
        return True

    def stop(self, slot) -> bool:
        """Stop serving ``slot`` (the child stops once no member runs); False: not a member."""
        group = self.of(slot)
        if group is None or slot.child is not group.child:
            return False
        slot.state, slot.child = "stopped", None
        if any(s.state in ("running", "backoff") for s in self.members(group)):
            self.write(group)
        elif group.child is not None:
            group.child.stop()
            group.child = None
        return True
