"""What the user sees and selects: the hierarchical menu, the event bus, stimuli, selectors.

Nothing here processes signals: a selector hands option indices to the menu, the menu
turns them into commands published on the bus.
"""

from ..events import Event, EventBus, Subscription
from .menu import Command, HierarchicalMenu, Option, State
from .selectors import ReplaySelector, Selection, SimulatedSelector
from .stimuli import FlickerStimuli, check_frequencies, flicker, frequency_conflicts

__all__ = ["Event", "EventBus", "Subscription", "Command", "HierarchicalMenu", "Option",
           "State", "ReplaySelector", "Selection", "SimulatedSelector", "FlickerStimuli",
           "check_frequencies", "flicker", "frequency_conflicts"]
