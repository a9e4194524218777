"""The lexicon: the English words and phrases that name each class, for reading descriptions people write.

One home. Each class is named by its own name, by the OSM tag values that the taxonomy's rules map to it (so a
new rule brings its words along: `fast_food` reads as "fast food"), and by the everyday words below. The runtime
never imports this module: `lexicon_manifest()` goes into the bundle manifest (templates.lexicon), versioned with
the taxonomy, and the runtime's reader (toloc_edge/reader/) reads it from there.

Every phrase names exactly one class (checked on import). Phrases are lower case, words separated by one space,
singular where English has a singular (the reader finds "benches" from "bench"). Tag values that are no everyday
word for the class ("service", "primary", "platform", "stop") stay out: TAG_VALUES_NOT_WORDS.
"""

from __future__ import annotations

from maps.taxonomy import ALL_CLASSES, TAG_RULES, TAXONOMY_VERSION

LEXICON_VERSION = 1

# Tag values that do not name their class in English: road grades, shared words ("platform" is also a
# transport stop, "stop" a verb), OSM jargon.
TAG_VALUES_NOT_WORDS = frozenset(
    {
        "primary", "secondary", "tertiary", "unclassified", "residential", "service", "trunk", "road", "track",
        "motorway_link", "trunk_link", "primary_link", "secondary_link", "tertiary_link", "corridor", "platform",
        "stop", "stop_position", "recreation_ground", "water_point", "waste_disposal", "bus_guideway",
        "turning_circle", "give_way", "guard_rail", "lift_gate", "swing_gate", "city_wall", "food_court",
        "village_green", "scrub", "basin", "mast", "pedestrian",
    }
)  # fmt: skip

EVERYDAY_WORDS: dict[str, tuple[str, ...]] = {
    "building": ("house", "home", "apartment", "apartment building", "apartment block", "block of flats",
                 "office building", "tower block", "skyscraper", "church", "school", "hotel", "warehouse",
                 "garage", "shed", "hall", "museum", "library", "station building", "facade", "post office",
                 "hospital", "bank", "university", "town hall", "city hall", "theatre", "theater", "cinema",
                 "cathedral", "chapel", "mosque", "temple", "synagogue", "castle", "palace", "kindergarten",
                 "tower", "office", "hostel", "train station", "railway station", "cottage", "villa", "barn"),
    "parking": ("car park", "parking lot", "parking area", "parking space", "parking place", "parking garage"),
    "playground": ("play area", "play park", "swing", "slide", "sandbox", "sandpit", "jungle gym", "climbing frame"),
    "grass": ("lawn", "grassy area", "grass area", "field", "turf", "grassland"),
    "park": ("garden", "gardens", "public garden", "city park", "green space"),
    "forest": ("wood", "woods", "woodland", "thicket"),
    "water": ("pond", "lake", "river", "canal", "pool", "sea", "harbour", "harbor", "bay", "stream", "creek",
              "channel", "waterfront", "shore", "fjord", "reservoir", "riverbank", "river bank", "seafront"),
    "fence": ("railing", "guardrail", "guard rail", "barrier", "chain link fence", "metal fence"),
    "wall": ("retaining wall", "stone wall", "brick wall", "city wall", "low wall"),
    "hedge": ("hedgerow", "bush", "shrub", "shrubbery"),
    "kerb": ("curb", "curbstone", "kerbstone", "road edge"),
    "cycleway": ("bike lane", "bike path", "bicycle path", "bicycle lane", "cycle path", "cycle lane", "bikeway",
                 "cycle track", "bike track", "cycling path"),
    "path": ("sidewalk", "pavement", "footpath", "footway", "walkway", "trail", "stairs", "staircase", "stair",
             "step", "pedestrian path", "promenade", "boardwalk", "walking path", "foot path", "side walk",
             "gravel path", "pathway", "footbridge", "foot bridge", "pedestrian bridge"),
    "road": ("street", "lane", "avenue", "boulevard", "highway", "motorway", "alley", "alleyway", "driveway",
             "roadway", "carriageway", "side street", "main road", "main street", "pedestrian street", "square",
             "town square", "plaza", "pedestrian area", "pedestrian zone",
             "bridge", "road bridge"),
    "busway": ("bus lane", "bus road", "bus only lane", "bus way"),
    "tree row": ("row of trees", "line of trees", "avenue of trees", "row of tree", "treeline", "tree line"),
    "parking entrance": ("garage entrance", "car park entrance", "parking garage entrance", "entrance to a garage",
                         "underground parking entrance", "parking lot entrance"),
    "street lamp": ("lamp post", "lamppost", "street light", "streetlight", "street lamp", "lamp", "light pole",
                    "lamp pole", "street lighting"),
    "junction": ("intersection", "crossroads", "roundabout", "mini roundabout", "turning circle", "road junction",
                 "turning area"),
    "traffic signal": ("traffic light", "traffic lights", "stoplight", "stop light", "signal", "traffic signals",
                       "pedestrian light"),
    "stop sign": ("stop sign",),
    "give way sign": ("give way", "yield sign", "give way sign"),
    "bus stop": ("bus shelter", "bus station", "tram stop"),
    "stop area": ("stop position", "transit stop", "public transport stop", "platform"),
    "crossing": ("crosswalk", "zebra crossing", "zebra", "pedestrian crossing", "crossing point", "cross walk"),
    "gate": ("gateway", "barrier gate", "boom gate"),
    "bollard": ("post", "bollards"),
    "gas station": ("petrol station", "filling station", "fuel station", "service station", "gas pump", "petrol"),
    "bicycle parking": ("bike rack", "bicycle rack", "bike parking", "bike stand", "bicycle stand", "cycle rack",
                        "cycle parking", "bike shelter", "parked bike", "parked bicycle", "bike", "bicycle"),
    "charging station": ("charger", "ev charger", "charging point", "car charger", "charge point",
                         "electric car charger"),
    "shop": ("store", "kiosk", "supermarket", "bakery", "boutique", "grocery", "grocery store", "market",
             "newsagent", "convenience store", "hairdresser", "butcher", "florist", "shopfront", "storefront",
             "mall", "shopping centre", "shopping center"),
    "restaurant": ("cafe", "café", "coffee shop", "diner", "pizzeria", "bistro", "eatery", "takeaway",
                   "burger place", "ice cream shop", "snack bar", "canteen", "coffee place"),
    "bar": ("pub", "tavern", "beer garden", "club", "night club", "wine bar", "brewery"),
    "vending machine": ("ticket machine", "snack machine", "vending", "pay machine", "parking meter"),
    "pharmacy": ("chemist", "drugstore", "apotek"),
    "tree": ("oak", "birch", "maple", "pine", "linden", "elm", "chestnut", "palm", "palm tree", "spruce"),
    "stone": ("boulder", "big rock"),
    "ATM": ("cash machine", "cashpoint", "cash point", "bank machine", "cash dispenser"),
    "toilets": ("toilet", "restroom", "public toilet", "wc", "bathroom", "loo", "lavatory", "public restroom"),
    "water fountain": ("drinking fountain", "drinking water", "water tap", "water point", "bubbler"),
    "bench": ("park bench", "seat", "picnic table", "bench seat", "seating"),
    "waste basket": ("bin", "trash can", "garbage can", "litter bin", "rubbish bin", "trash bin", "garbage bin",
                     "dustbin", "waste bin", "trash", "wastebasket", "litter basket"),
    "post box": ("mailbox", "mail box", "postbox", "letterbox", "letter box", "postal box"),
    "artwork": ("statue", "sculpture", "monument", "memorial", "mural", "art installation", "public art"),
    "recycling station": ("recycling bin", "recycling container", "recycling point", "recycling bank",
                          "bottle bank", "recycling"),
    "clock": ("public clock", "street clock", "clock tower"),
    "fire hydrant": ("hydrant", "fireplug"),
    "pole": ("flagpole", "flag pole", "utility pole", "power pole", "telephone pole", "traffic sign", "road sign",
             "street sign", "sign post", "signpost", "flag", "electricity pole", "mast"),
    "street cabinet": ("utility box", "utility cabinet", "electrical box", "electric box", "control box",
                       "junction box", "electrical cabinet", "telecom box", "switch box", "traffic box"),
}  # fmt: skip


def _tag_words() -> dict[str, list[str]]:
    """Each class's OSM tag values as words ("fast_food" -> "fast food"), from the taxonomy's rules."""
    words: dict[str, list[str]] = {cls: [] for cls in ALL_CLASSES}
    for rule in TAG_RULES:
        for value in sorted(rule.values or ()):
            if value not in TAG_VALUES_NOT_WORDS:
                words[rule.cls].append(value.replace("_", " "))
    return words


def class_phrases() -> dict[str, list[str]]:
    """Every class with the phrases that name it: its own name, its tag words, its everyday words; no repeats."""
    tags = _tag_words()
    phrases: dict[str, list[str]] = {}
    for cls in ALL_CLASSES:
        candidates = [cls.casefold(), *tags[cls], *EVERYDAY_WORDS.get(cls, ())]
        phrases[cls] = list(dict.fromkeys(" ".join(p.casefold().split()) for p in candidates))
    return phrases


def lexicon_manifest() -> dict[str, object]:
    """The lexicon as the bundle manifest carries it (templates.lexicon): plain lists, no build code needed."""
    return {"version": LEXICON_VERSION, "taxonomy_version": TAXONOMY_VERSION, "classes": class_phrases()}


def _check_lexicon() -> None:
    """Every phrase names one class only, and every everyday entry names a class of the taxonomy."""
    unknown = set(EVERYDAY_WORDS) - set(ALL_CLASSES)
    if unknown:
        raise AssertionError(f"lexicon entries for classes not in the taxonomy: {sorted(unknown)}")
    owner: dict[str, str] = {}
    for cls, phrases in class_phrases().items():
        for phrase in phrases:
            if owner.setdefault(phrase, cls) != cls:
                raise AssertionError(f"lexicon phrase {phrase!r} names both {owner[phrase]!r} and {cls!r}")


_check_lexicon()
