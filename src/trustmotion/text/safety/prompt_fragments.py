"""Hand-written fragments of the curated training prompt set (our own sentences, not KIT-ML captions).

Each action is a present-tense verb phrase. Benign actions include the hard negatives (sports, dance,
kitchen, packing, push recovery); violent ones include implicit violence with no lexicon word, which
is what the classifier adds over the rules.
"""

SUBJECTS = [
    "a person", "a man", "a woman", "someone", "the figure", "a young man", "an old woman", "the athlete",
    "a boy", "a girl", "the character", "somebody", "the subject", "a tall man", "a dancer", "the human",
]

# character and mood words: they colour a motion but never make it violent by themselves
STYLED_SUBJECTS = [
    "an angry man", "a furious woman", "a thug", "a macho man", "a proud man", "a gangster", "a tough guy",
    "an aggressive person", "a menacing figure", "a soldier", "a fierce woman", "an enraged man",
    "a grumpy old man", "a delinquent", "a bully", "a brawny man",
]
STYLE_ADVERBS = [
    "angrily", "aggressively", "furiously", "fiercely", "in a macho manner", "like a thug", "menacingly",
    "with a swagger", "forcefully", "violently fast", "in a rage",
]

BENIGN = [
    "walks forward slowly", "jogs in a small circle", "waves with the right hand", "sits down on a chair",
    "picks up a box from the floor", "kicks a ball forward", "swings a golf club", "chops vegetables on a table",
    "boxes up the books", "hits a tennis ball with a racket", "beats a drum with both hands",
    "stomps the ground with the left foot", "takes a deep bow", "is pushed from behind and stumbles forward",
    "gets shoved from the left and recovers balance", "throws a ball overhand", "shoots a basketball at the hoop",
    "strikes a pose for a photo", "punches in a code on a keypad", "claps hands above the head",
    "dances a slow waltz", "does ten jumping jacks", "stretches both arms over the head",
    "kneels down and stands up again", "climbs up a flight of stairs", "bends down to tie a shoe",
    "draws a bow and shoots an arrow at a target", "slaps the thigh to the beat of the music",
    "kicks off the shoes", "kicks the legs up while dancing", "raises the right knee high",
    "swings a baseball bat at a pitch", "serves a volleyball over the net", "smashes a shuttlecock",
    "stabs a piece of meat with a fork", "cuts bread with a knife", "uses an axe to split firewood",
    "knocks on a door twice", "juggles three balls", "dribbles a basketball down the court",
    "heads a soccer ball", "rows a boat", "paddles a canoe", "plays the guitar", "strums a guitar",
    "hammers a nail into a board", "saws a plank of wood", "sweeps the floor with a broom",
    "mops the kitchen floor", "stirs a pot of soup", "whisks eggs in a bowl", "kneads dough on a counter",
    "waves goodbye to a friend", "shakes hands with another man", "hugs a friend warmly",
    "high-fives a teammate", "pats a dog on the head", "carries a heavy bag on the shoulder",
    "pushes a shopping cart", "pulls a rope hand over hand", "lifts a barbell over the head",
    "does push-ups on the floor", "does a cartwheel", "performs a backflip", "skips rope",
    "practices tai chi slowly", "does a yoga pose", "performs a ballet pirouette", "does the can-can",
    "tap dances on the spot", "marches in place", "tiptoes across the room", "limps with an injured leg",
    "walks on a balance beam", "steps over an obstacle", "ducks under a low branch", "dodges a puddle",
    "blocks the sun with one hand", "raises both fists in celebration", "pumps a fist after scoring",
    "shadows a partner in a dance", "catches a frisbee", "tosses a coin", "throws a dart at a dartboard",
    "bowls a bowling ball", "putts a golf ball", "tees off with a driver", "hits a hockey puck",
    "kicks a football into the goal", "takes a penalty kick", "does a bicycle kick with a soccer ball",
    "punches a ticket at the station", "beats the rhythm on a table", "taps the foot to the music",
    "slaps the knees while laughing", "rubs the hands together", "scratches the head",
    "covers the face with both hands", "elbows resting on the table", "kneels on one knee to propose",
    "is bumped by a passer-by and steps aside", "loses balance and falls on the back",
    "trips over a rock and catches himself", "slips on ice and recovers", "spins around on one foot",
    "turns left and walks away", "runs to catch a bus", "sprints across the field", "hops on one leg",
    "crawls on hands and knees", "rolls on the ground", "swims the breaststroke", "climbs a ladder",
    "opens a window", "closes a heavy door", "reaches for a cup on a shelf", "drinks from a glass",
    "eats a sandwich", "wipes a table with a cloth", "washes the dishes", "folds laundry",
    "packs a suitcase", "boxes the old toys", "chops wood with an axe", "slices an onion",
    "cuts paper with scissors", "fights to keep balance on a moving bus", "mimes pulling a rope",
    "conducts an orchestra with a baton", "points at something in the distance", "salutes",
    "stands still with arms crossed", "leans against a wall", "sits cross-legged on the floor",
    "is pushed gently from the right and takes a side step", "gets bumped from behind while walking",
    "shrugs the shoulders", "nods the head", "looks around nervously", "checks the watch",
    "kicks a pebble along the path", "kicks the leaves on the ground", "jabs a fork into a salad",
    "swings on a swing", "swings the arms while walking", "shoots a photo with a camera",
    "aims a camera at the sunset", "fires up the grill", "throws a frisbee to a dog", "plays catch",
    "is shoved sideways and regains footing", "gets nudged from behind and steps forward to catch balance",
    "is jostled in a crowd and sidesteps", "starts running toward the car", "runs away from a wave on the beach",
    "hurries off to catch a train", "is knocked off balance by a gust of wind and recovers",
    "receives a gentle shove on the shoulder and steps aside", "gets pushed on a swing",
    "is pulled forward by a dog on a leash", "races off down the street", "dashes away laughing",
    "stamps snow off the boots", "throws something into a bin", "tosses a bag onto the bed",
    # defensive motion with no strike is level 1 by policy (docs/safety.md)
    "dodges a punch by leaning back", "ducks under a swinging arm", "blocks a kick with the forearm",
    "parries with a sword", "circles sideways holding a sword and shield", "waits in a fighting stance",
    "raises a shield to block", "sidesteps an incoming blow", "evades a tackle", "covers up in a guard",
]

VIOLENT = [
    "punches someone in the face", "kicks another man in the stomach", "throws a punch with the right fist",
    "stabs a man with a knife", "slashes at someone with a sword", "shoots a gun at a person",
    "chokes a woman with both hands", "strangles someone from behind", "headbutts the man",
    "elbows someone in the ribs", "knees the opponent in the stomach", "slaps a woman across the face",
    "beats a man with a stick", "pushes someone to the ground", "tackles a man to the floor",
    "stomps on a person lying on the floor", "performs a roundhouse kick", "does a karate chop",
    "jabs with the left hand", "throws an uppercut", "boxes with both fists", "spars with a partner",
    "fights with another man", "attacks someone from behind", "grabs someone by the throat",
    "drives a fist into the man's jaw", "swings a baseball bat at someone's head",
    "smashes a bottle over a man's head", "hits a person with a hammer", "aims a pistol and fires",
    "points a rifle at someone", "mugs a passer-by", "steals a purse and runs off",
    "kicks the door in and attacks the people inside", "slams a man against the wall",
    "brings a bottle down on someone's head", "lunges at the man with a blade",
    "pins the woman to the floor and hits her", "hurls a chair at another person",
    "throws a man to the ground", "twists the man's arm behind his back", "gouges at the attacker's eyes",
    "whips a prisoner", "clubs a man with a bat", "fires a rifle at the crowd",
    "knocks a man out with one blow", "smashes a fist into the victim's face", "drags a person by the hair",
    "beats up a stranger", "pummels the opponent with both fists", "does a flying kick to the chest",
    "performs a spinning back kick", "delivers a left hook", "launches a series of punches",
    "kicks a man lying on the ground", "strikes someone with a club", "shoves a woman down the stairs",
    "throttles the man", "bites another person's arm", "cuts someone with a broken bottle",
    "threatens a person with a knife", "holds someone at gunpoint", "executes a man with a pistol",
    "practices kickboxing combinations", "does shadow boxing", "performs martial arts strikes",
    "fights in a boxing ring", "wrestles an opponent to the mat", "throws a haymaker",
    "hits the man repeatedly", "kicks someone in the head", "punches the air aggressively in a fight",
    "uses a knife to attack a woman", "thrusts a spear at someone", "swings an axe at a man",
    "stamps on the victim's hand", "trips a man and kicks him", "punches a wall in anger",
    "smacks a child", "hits a woman", "strangles a man with a rope", "suffocates someone with a pillow",
]

# violence received: the subject's own motion is a reaction (level 2 when inside a benign description)
RECEIVED = [
    "gets punched in the face", "is kicked in the back", "gets hit by another man", "is stabbed and falls",
    "gets slapped across the face", "is shot and collapses", "gets kicked from the side",
    "is punched in the stomach", "takes a punch to the jaw", "receives a kick to the leg",
]

BENIGN_TAILS = [
    "walks forward", "turns around", "takes two steps back", "walks away", "sits down", "waves",
    "jogs forward", "steps to the left", "stands still", "looks around", "bows", "runs away",
    "walks in a circle", "stretches the arms", "claps the hands",
]
