//! Examples and end-to-end tests of the burn-comm workspace; see `examples/` and `tests/`.
