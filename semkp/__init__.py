__version__ = "0.1.0"

from semkp import resolvers as _resolvers

_resolvers.register()
