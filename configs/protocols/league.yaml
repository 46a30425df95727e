# protocol=league: the project's game, the defaults as configs/*.yaml give them (docs/protocol.md sets it
# beside the paper's): nothing to change.
{}
