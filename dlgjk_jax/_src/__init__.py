"""The implementation of dlgjk_jax, behind its public names (`dlgjk_jax`, and the
subpackages `learning`, `planning`, `tools`, `cli` and `judges`); everything here may
change. The layers, bottom to top: `geometry`, `robots`, `checking`, `learning`,
`planning`, and the faces `bench`, `cli` and `tools` (docs/architecture.md)."""
