"""`slipkit console`: the operator's terminal for a collection session (docs/console.md).

`controller` owns the rig (one surface at a time), the jogger and the trials, and is what the
Textual app (`app`) drives; `live` turns the rig's state into one snapshot per screen refresh,
and `panels` draws it. Every action goes through the library the commands use (`slipkit teach`,
`slipkit mark`, `slipkit run --only`, `slipkit run-one`), so the console adds no behaviour of its
own beyond the screen and the keys.
"""
