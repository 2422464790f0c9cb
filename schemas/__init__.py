"""Wire contract of the safewbc stack: pydantic v2 messages and the topic registry.

Services share only this package and the `safewbc` library. See `schemas/messages.py` for the
message types and `schemas/topics.py` for the key expressions.
"""

from .messages import *  # noqa: F401,F403
from .topics import TOPICS, Topic, key, liveliness_key  # noqa: F401
