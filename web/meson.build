# The browser sketch client arrives with its own issue; the server will serve it.
