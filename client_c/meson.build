# The C client library, CLI and load generator arrive with the server issue.
