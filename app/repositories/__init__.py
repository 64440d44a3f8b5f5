"""The only code that builds SQL: one module per aggregate, functions take a Session."""
