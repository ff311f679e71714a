"""Post-test analysis: metrics of a test against a reference, and the pure-numerical reference itself."""
