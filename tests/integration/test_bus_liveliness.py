"""brooks.bus.Liveliness over a real router: bounded, and blind to names that are no key chunk."""

from __future__ import annotations

import pytest
from conftest import wait_for

from brooks import bus


@pytest.mark.timeout(60)
def test_liveliness_tracks_at_most_its_limit_and_only_valid_names(router, client):
    key = router.keys.alive_behaviours("r0")
    live = bus.Liveliness(client, key)
    liveliness = client.liveliness()
    tokens = [liveliness.declare_token(router.keys.alive_behaviour("r0", "avoid"))]
    tokens.append(liveliness.declare_token(router.keys.alive_behaviour("r0", "x" * 65)))
    tokens += [
        liveliness.declare_token(router.keys.alive_behaviour("r0", f"ghost{i}"))
        for i in range(bus.MAX_TOKENS + 10)
    ]
    try:
        wait_for(lambda: live.ignored >= 11, 20, what="the extra and bad names to be ignored")
        names = live.names
        assert len(names) == bus.MAX_TOKENS and "avoid" in names and "x" * 65 not in names
        tokens[0].undeclare()
        wait_for(lambda: "avoid" not in live.names, 10, what="a token to go")
    finally:
        for t in tokens[1:]:
            t.undeclare()
        live.undeclare()
