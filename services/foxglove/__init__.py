"""The Foxglove bridge: a running stack's messages as Foxglove's well-known schemas, live over
Foxglove's WebSocket protocol and/or into a Foxglove-native MCAP file (docs/recording.md,
"Foxglove").

``shapes`` builds the Foxglove messages (pure geometry, SI units), ``translate`` turns each Brooks
message into them (pure, no transport), ``sinks`` owns the WebSocket server and the MCAP writer,
``feed`` is the Zenoh node (subscriptions, queries, bounds) and ``service`` the main loop and the
``brooks foxglove`` command.
"""
