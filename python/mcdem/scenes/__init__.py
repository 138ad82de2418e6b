"""Scenes: the physical set-ups built on the engine API — packing generation
(:mod:`.packing`), the uniaxial compression (:mod:`.compression`), dense simple shear with
Lees–Edwards boundaries (:mod:`.shear`) and the measured hydrogel514 set-up
(:mod:`.hydrogel514`).

Layer rule: imports the engine API, the reference solvers and the leaves; never a workflow
or the CLI.
"""
