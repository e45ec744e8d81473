# The binary protocol codec (spec + one C codec) arrives with the server issue.
