r"""``pkpbo serve``: a session file served to the passenger's and the engineer's browser.

Needs the ``web`` extra: ``pip install 'botorch-pkpbo[web]'``.
"""
