"""stub"""

def configure(p):
    """x"""


def run(args):
    """x"""
    return 0
