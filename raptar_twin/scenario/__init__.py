"""What a campaign is, as the user writes it: TOML -> validated frozen ``Scenario``
(errors name file, field and value), shipped scenarios by name, the ordered scan grid, and the
impairment profiles that overlay a scenario for fidelity studies. Imports neither MuJoCo nor OMPL."""
