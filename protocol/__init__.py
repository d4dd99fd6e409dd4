"""cooptrack protocol package: the cooptrack MAVLink dialect and everything that turns its
messages into bytes and back.

Modules (import what you need; importing has no side effects):

- ``protocol.dialect``: the generated pymavlink module, registration with stock pymavlink.
- ``protocol.generate``: regenerate ``protocol/_generated/cooptrack.py`` from ``cooptrack.xml``.
- ``protocol.codec``: sans-IO MAVLink 2 codec (``Codec``), counters, received-message helpers.
- ``protocol.signing``: ``SigningConfig``, signature and replay checks, ``wall_clock_timestamp``.
- ``protocol.units``: degE7/mm/cdeg/us conversions and ``GeoOrigin`` (geodetic <-> local NED).
- ``protocol.messages``: typed, validated dataclasses for the custom messages.
- ``protocol.udp_link``, ``protocol.bus``, ``protocol.tlog``: UDP link, in-memory lockstep bus,
  tlog writer and readers.
"""
