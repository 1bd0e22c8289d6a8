# Paraphrases by corpus content: more ways people say each action, to train on beside the corpus captions
# (`trustmotion data paraphrases`, issue 26). The corpus captions put every action in one construction
# ("<subject> <verb>s ..."); people also write progressives ("a person is sidestepping"), captions without a
# verb ("person walking forward"), nouns with a light verb ("performs a cartwheel") and short sequences
# ("walks forward and stops"). Written from what each content's motion shows, not from benchmark prompts.
# A content ending in -left (or -left-hand) gets its -right twin by swapping left and right words, unless
# the twin is written out.

subjects:
  - a person
  - the person
  - someone
  - a man
  - a woman
  - the man
  - the woman
  - a human
  - the human
  - the subject
  - a subject
  - a guy
  - a boy
  - a girl
  - an adult
  - a figure
  - an individual
  - a young man
  - an old woman
  - a tall man
  - a human figure
  - person

# How a phrase is put: {s} a subject, {does} a third-person phrase, {doing} a gerund phrase, {noun} a noun phrase.
# No manner words here ("slowly"): the corpus sample's own style decides its manner. A frame listed twice is
# drawn twice as often (the plain forms).
frames:
  does:
    - "{s} {does}."
    - "{s} {does}."
    - "{s} {does} and then stops."
    - "{s} {does} and then stands still."
    - "{s} stands still, then {does}."
  doing:
    - "{s} is {doing}."
    - "{s} is {doing}."
    - "{s} {doing}."
    - "{s} starts {doing}."
  noun:
    - "{s} does {noun}."
    - "{s} performs {noun}."
    - "{s} is doing {noun}."
    - "{s} executes {noun}."
    - "{noun}."

contents:
  walk:
    does: [walks forward, walks straight, takes a few steps forward, goes forward, walks in a straight line,
           steps forward several times, walks ahead, strides forward, marches forward, moves forward step by step,
           walks a few steps]
    doing: [walking forward, walking straight ahead, walking, taking steps forward, going forward on foot,
            strolling forward, striding ahead]
    noun: [a walk forward, a few steps forward, a straight walk, a forward walk]
  walk-back:
    does: [walks backwards, steps back, takes a few steps backwards, walks in reverse, goes backwards,
           moves back step by step, backs away]
    doing: [walking backwards, stepping back, moving backwards, walking in reverse, backing up]
    noun: [a few steps backwards, a backward walk, steps back]
  walk-left:
    does: [walks sideways to the left, steps sideways to the left, sidesteps to the left, takes side steps to the left,
           shuffles to the left, moves to the left side, goes sideways to the left, crosses to the left sideways]
    doing: [walking sideways to the left, sidestepping to the left, stepping to the left side, moving sideways left,
            side stepping to the left]
    noun: [a sidestep to the left, side steps to the left, a sideways walk to the left, a few steps to the left side]
  walk-turn-left:
    does: [turns left, turns to the left, walks and turns left, makes a left turn, takes a left turn,
           walks forward and turns to the left, walks in a circle to the left, goes around to the left,
           walks forward then turns left, changes direction to the left, walks in an arc to the left,
           turns ninety degrees to the left while walking]
    doing: [turning left, walking and turning to the left, making a left turn, walking in a circle to the left,
            walking in an arc to the left, turning to the left while walking]
    noun: [a left turn, a turn to the left, a walk in a left curve, a circle to the left]
  turn-left:
    does: [turns left on the spot, turns to the left in place, rotates to the left, turns around to the left,
           spins to the left in place, turns left without stepping away, pivots to the left, turns to face the left]
    doing: [turning left on the spot, turning to the left in place, rotating to the left, pivoting to the left,
            turning around to the left]
    noun: [a turn to the left on the spot, a left turn in place, a rotation to the left, a pivot to the left]
  run:
    does: [runs, runs forward, jogs, jogs forward, runs straight ahead, runs a short distance, goes for a jog,
           runs in a straight line, jogs a few steps forward, trots forward]
    doing: [running, running forward, jogging, jogging forward, running straight ahead, jogging in a straight line]
    noun: [a run forward, a short jog, a jog forward, a short run]
  run-back:
    does: [runs backwards, jogs backwards, runs in reverse, jogs back]
    doing: [running backwards, jogging backwards, running in reverse]
    noun: [a run backwards, a backward jog]
  run-left:
    does: [runs to the left, jogs to the left, runs and turns left, runs in a curve to the left,
           runs in a circle to the left, turns left while running]
    doing: [running to the left, jogging to the left, running in a curve to the left, running in a circle to the left]
    noun: [a run to the left, a run in a left curve, a jog to the left]
  dash:
    does: [sprints, sprints forward, dashes forward, runs fast, runs as fast as possible, bolts forward,
           rushes forward, races ahead, runs quickly forward]
    doing: [sprinting, sprinting forward, dashing forward, running fast, running very quickly, racing ahead]
    noun: [a sprint, a short sprint, a dash forward, a fast run]
  sneak:
    does: [sneaks forward, tiptoes forward, creeps forward quietly, walks on tiptoes, sneaks ahead crouching,
           walks stealthily, moves forward quietly]
    doing: [sneaking forward, tiptoeing, creeping forward, walking on tiptoes, sneaking]
    noun: [a sneaky walk, a stealthy walk, a walk on tiptoes]
  zombie-walk:
    does: [walks like a zombie, staggers forward like a zombie, lurches forward with the arms out]
    doing: [walking like a zombie, staggering like a zombie]
    noun: [a zombie walk]
  crawl:
    does: [crawls, crawls forward, crawls on all fours, crawls on the floor, goes forward on hands and knees,
           creeps on all fours, moves on the ground on hands and knees]
    doing: [crawling, crawling forward, crawling on all fours, crawling on the floor, crawling on hands and knees]
    noun: [a crawl, a crawl forward, a crawl on all fours]
  bow:
    does: [bows, bows down, bends forward to greet, leans forward politely, bows deeply, bows to someone,
           bends at the waist and straightens up, nods with the whole upper body]
    doing: [bowing, bowing down, bowing politely, bending forward in greeting]
    noun: [a bow, a deep bow, a polite bow, a bow of greeting]
  wave-left-hand:
    does: [waves with the left hand, waves the left hand, raises the left hand and waves, waves hello with the left hand,
           greets someone with the left hand, waves the left arm, lifts the left arm and waves it]
    doing: [waving with the left hand, waving the left hand, waving the left arm, waving hello with the left hand]
    noun: [a wave with the left hand, a left handed wave, a wave of the left arm]
  wave-both-hands:
    does: [waves with both hands, waves both arms, waves both hands above the head, raises both arms and waves,
           waves with both arms, greets someone with both hands]
    doing: [waving with both hands, waving both arms, waving both hands above the head]
    noun: [a wave with both hands, a two handed wave, a wave of both arms]
  bye:
    does: [waves goodbye, says goodbye with a hand, waves farewell, waves bye once]
    doing: [waving goodbye, saying goodbye with a hand]
    noun: [a goodbye wave, a farewell wave]
  byebye:
    does: [waves goodbye again and again, keeps waving farewell, waves bye bye]
    doing: [waving goodbye repeatedly, waving bye bye]
    noun: [a long goodbye wave]
  raise-up-left-hand:
    does: [raises the left hand, lifts the left arm, puts the left hand up, raises the left arm above the head,
           holds the left hand up, lifts the left hand high, raises the left arm and lowers it again]
    doing: [raising the left hand, lifting the left arm, holding the left hand up, raising the left arm up]
    noun: [a raise of the left arm, the left hand up]
  raise-up-both-hands:
    does: [raises both hands, lifts both arms, puts both hands up, raises both arms above the head, holds both arms up,
           lifts both hands high, puts the arms in the air]
    doing: [raising both hands, lifting both arms, holding both arms up, raising the arms]
    noun: [both arms up, a raise of both arms]
  guide:
    does: [shows the way, points in a direction, guides someone along, gestures toward the way to go]
    doing: [showing the way, pointing in a direction, guiding someone]
    noun: [a guiding gesture, a gesture showing the way]
  respond:
    does: [answers with a gesture, responds with the arms, reacts with a gesture]
    doing: [answering with a gesture, responding with the arms]
    noun: [a gesture of reply]
  call:
    does: [calls someone over, beckons someone, waves someone closer, calls out and gestures]
    doing: [calling someone over, beckoning]
    noun: [a beckoning gesture, a call with the hand]
  punch:
    does: [punches, punches forward, throws a punch, punches the air, boxes, jabs with the fist, throws punches,
           punches with the right fist, punches with the left fist, hits forward with a fist]
    doing: [punching, punching forward, boxing, throwing punches, punching the air, jabbing]
    noun: [a punch, a jab, a boxing punch, a series of punches, a straight punch]
  kick:
    does: [kicks, kicks forward, kicks with the right leg, kicks with the left leg, kicks the air, throws a kick,
           kicks high, lifts a leg and kicks, does a front kick, kicks out with a foot]
    doing: [kicking, kicking forward, kicking the air, kicking with one leg, kicking high]
    noun: [a kick, a front kick, a high kick, a side kick, a roundhouse kick, a kick forward]
  slash:
    does: [slashes with a sword, swings a sword down, cuts with a blade]
    doing: [slashing with a sword, cutting with a blade]
    noun: [a sword slash, a slash]
  stab:
    does: [stabs forward with a sword, thrusts a blade forward]
    doing: [stabbing with a sword, thrusting a sword]
    noun: [a sword thrust, a stab forward]
  sword-swing:
    does: [swings a sword, swings a sword around]
    doing: [swinging a sword]
    noun: [a sword swing]
  sword-combo:
    does: [attacks with a series of sword strikes, fights with a sword, strikes with a sword several times]
    doing: [fighting with a sword, attacking with a sword]
    noun: [a sword combo, a series of sword strikes]
  sword-counter:
    does: [blocks and strikes back with a sword, counters with a sword]
    doing: [countering with a sword]
    noun: [a sword counter]
  sword-kill:
    does: [finishes an opponent with a sword, strikes a final blow with a sword]
    doing: [finishing an opponent with a sword]
    noun: [a finishing sword strike]
  sword-jump-attack:
    does: [jumps and strikes down with a sword, leaps forward with a sword strike]
    doing: [jumping with a sword strike]
    noun: [a jumping sword attack]
  sword-spin-attack:
    does: [spins around and slashes with a sword, turns and strikes with a sword]
    doing: [spinning with a sword]
    noun: [a spinning sword attack]
  sword-feint:
    does: [fakes a sword strike, feints with a sword]
    doing: [feinting with a sword]
    noun: [a sword feint]
  parry:
    does: [parries with a sword, deflects a blow with a sword, blocks with a sword]
    doing: [parrying with a sword, blocking with a sword]
    noun: [a parry, a sword parry]
  shield-block:
    does: [blocks with a shield, raises a shield to block, holds a shield up to defend]
    doing: [blocking with a shield, holding up a shield]
    noun: [a shield block]
  shield-bash:
    does: [rams forward with a shield, pushes forward with a shield]
    doing: [bashing with a shield]
    noun: [a shield bash]
  standoff-circle:
    does: [circles an opponent warily, steps around in a fighting stance]
    doing: [circling in a fighting stance]
    noun: [a standoff]
  taunt:
    does: [taunts someone, provokes an opponent with gestures, mocks someone with a gesture]
    doing: [taunting, provoking someone]
    noun: [a taunt, a mocking gesture]
  dance-short:
    does: [dances, dances a little, dances in place, moves to music, dances a few steps, does a little dance,
           dances with the arms and legs, sways and dances, grooves to a beat]
    doing: [dancing, dancing a little, dancing in place, dancing to music, grooving to a beat]
    noun: [a dance, a short dance, a dance move, a few dance steps, a little dance, a dance routine]
  fall:
    does: [falls down, falls to the ground, falls over, collapses to the floor, trips and falls, drops to the ground]
    doing: [falling down, falling to the ground, collapsing, falling over]
    noun: [a fall, a fall to the ground]
  getup:
    does: [gets up from the floor, stands up from the ground, rises from lying down, gets back on the feet]
    doing: [getting up from the floor, standing up from the ground, getting back up]
  roll:
    does: [rolls on the floor, rolls forward, rolls over on the ground, does a forward roll, tumbles forward]
    doing: [rolling on the floor, rolling forward, rolling over]
    noun: [a roll, a forward roll, a somersault on the floor]
  flip:
    does: [does a flip, flips backwards, does a backflip, jumps and flips over]
    doing: [flipping, doing a backflip]
    noun: [a flip, a backflip, a back flip]
  cartwheel:
    does: [does a cartwheel, turns a cartwheel, cartwheels sideways]
    doing: [doing a cartwheel, cartwheeling]
    noun: [a cartwheel]
  spin:
    does: [spins around, spins in place, twirls around, spins on the spot, turns in a full circle, pirouettes,
           spins around several times]
    doing: [spinning around, spinning in place, twirling, turning in a full circle]
    noun: [a spin, a pirouette, a twirl, a full turn on the spot]
  jump:
    does: [jumps forward, leaps forward, jumps ahead, does a long jump]
    doing: [jumping forward, leaping forward]
    noun: [a jump forward, a long jump, a leap forward]
  dodge:
    does: [dodges to the side, ducks out of the way, evades a blow]
    doing: [dodging, ducking]
    noun: [a dodge]
