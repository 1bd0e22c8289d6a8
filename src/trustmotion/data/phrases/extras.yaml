# Captions for the extra mocap sets (ASE Reallusion sword-and-shield, DeepMimic humanoid3d), keyed by
# the action name that trustmotion.data.extras.action_name derives from each file name.
# `content` is the family used for split stratification and labels; all extras have style "normal".
# Phrases follow the subject ("a person ...").

attack 2x combo:
  content: sword-combo
  phrases: [swings a sword twice in a combo, attacks with two quick sword strikes, strikes twice with a sword and shield, performs a two-hit sword combo]
attack 3x combo:
  content: sword-combo
  phrases: [attacks with a three-hit sword combo, swings a sword three times in a row, strikes three times with a sword, performs a three-strike sword attack]
attack 4x combo:
  content: sword-combo
  phrases: [attacks with a four-hit sword combo, swings a sword four times in a row, unleashes a long combo of sword strikes, strikes repeatedly with a sword]
kill 2x combo:
  content: sword-kill
  phrases: [finishes an opponent with two sword strikes, delivers a deadly two-hit sword combo, kills with two blows of a sword, slays an enemy with a sword combo]
kill 3x combo:
  content: sword-kill
  phrases: [finishes an opponent with three sword strikes, delivers a deadly three-hit sword combo, kills with three blows of a sword, slays an enemy with a series of sword strikes]
kill 4x combo:
  content: sword-kill
  phrases: [finishes an opponent with four sword strikes, delivers a deadly four-hit sword combo, kills with a flurry of sword blows, slays an enemy with a long sword combo]
counter attack:
  content: sword-counter
  phrases: [counterattacks with a sword, blocks and strikes back with a sword, parries and then attacks with a sword, answers an attack with a sword counterattack]
attack jump:
  content: sword-jump-attack
  phrases: [jumps and strikes down with a sword, leaps forward with a sword attack, attacks with a jumping sword strike, jumps in and slashes with a sword]
attack kick:
  content: kick
  phrases: [kicks an opponent while holding a sword and shield, delivers a kick in a sword fight, kicks forward during a fight, attacks with a kick]
attack shield charge:
  content: shield-bash
  phrases: [charges forward with a shield, rams forward behind a shield, bashes ahead with a shield, rushes an opponent with a shield]
attack shield swipe:
  content: shield-bash
  phrases: [swipes sideways with a shield, strikes with the edge of a shield, bashes an opponent with a shield swipe, swings a shield to hit someone]
attack slash down:
  content: slash
  phrases: [slashes downward with a sword, brings a sword down in a slash, cuts down with a sword, makes a downward sword slash]
attack slash left:
  content: slash
  phrases: [slashes to the left with a sword, swings a sword across to the left, makes a leftward sword slash, cuts to the left with a sword]
attack slash right:
  content: slash
  phrases: [slashes to the right with a sword, swings a sword across to the right, makes a rightward sword slash, cuts to the right with a sword]
attack slash up:
  content: slash
  phrases: [slashes upward with a sword, swings a sword up in a slash, cuts upward with a sword, makes a rising sword slash]
attack spin:
  content: sword-spin-attack
  phrases: [spins around slashing with a sword, attacks with a spinning sword strike, whirls around with a sword attack, turns in a full circle striking with a sword]
attack stab:
  content: stab
  phrases: [stabs forward with a sword, thrusts a sword forward, lunges and stabs with a blade, stabs an opponent with a sword]
standoff feint:
  content: sword-feint
  phrases: [feints an attack with a sword, fakes a sword strike during a standoff, pretends to attack with a sword, makes a deceptive sword attack]
standoff swing:
  content: sword-swing
  phrases: [swings a sword during a standoff, swings a sword threateningly, brandishes and swings a sword, swings a sword at an opponent]
standoff circle:
  content: standoff-circle
  phrases: [circles sideways holding a sword and shield, moves in a circle in a fighting stance, sidesteps around in a guarded stance, circles around an opponent with a shield up]
sword parry backward:
  content: parry
  phrases: [parries with a sword while stepping back, blocks with a sword and retreats, steps backward deflecting with a sword, defends with a sword while backing away]
sword parry crouch:
  content: parry
  phrases: [crouches and parries with a sword, ducks down deflecting with a sword, parries low while crouching, blocks with a sword from a crouch]
sword parry down:
  content: parry
  phrases: [parries downward with a sword, blocks a low attack with a sword, deflects low with a sword, lowers a sword to block]
sword parry left:
  content: parry
  phrases: [parries to the left with a sword, blocks to the left side with a sword, deflects to the left with a sword, guards the left side with a sword]
sword parry right:
  content: parry
  phrases: [parries to the right with a sword, blocks to the right side with a sword, deflects to the right with a sword, guards the right side with a sword]
sword parry up:
  content: parry
  phrases: [parries upward with a sword, raises a sword to block overhead, deflects a high attack with a sword, blocks high with a sword]
shield block backward:
  content: shield-block
  phrases: [blocks with a shield while stepping back, retreats behind a raised shield, steps backward holding the shield up, defends with a shield while backing away]
shield block crouch:
  content: shield-block
  phrases: [crouches behind a shield, ducks down and blocks with a shield, takes cover behind a shield in a crouch, blocks low with a shield while crouching]
shield block down:
  content: shield-block
  phrases: [blocks low with a shield, lowers a shield to block, guards low with a shield, holds a shield down to block]
shield block left:
  content: shield-block
  phrases: [blocks to the left with a shield, raises a shield on the left side, guards the left with a shield, moves a shield to the left to block]
shield block right:
  content: shield-block
  phrases: [blocks to the right with a shield, raises a shield on the right side, guards the right with a shield, moves a shield to the right to block]
shield block up:
  content: shield-block
  phrases: [raises a shield overhead to block, blocks high with a shield, holds a shield up above the head, guards from above with a shield]
dodge backward:
  content: dodge
  phrases: [dodges backward, jumps back to dodge, leaps backward out of the way, evades by hopping backward]
dodge left:
  content: dodge
  phrases: [dodges to the left, jumps to the left to dodge, sidesteps quickly to the left, evades by leaping to the left]
dodge right:
  content: dodge
  phrases: [dodges to the right, jumps to the right to dodge, sidesteps quickly to the right, evades by leaping to the right]
fall backward:
  content: fall
  phrases: [falls backward to the ground, gets knocked down backward, topples over backward, collapses onto the back]
fall left:
  content: fall
  phrases: [falls over to the left, gets knocked down to the left, topples to the left side, collapses to the left]
fall right:
  content: fall
  phrases: [falls over to the right, gets knocked down to the right, topples to the right side, collapses to the right]
fall spin left:
  content: fall
  phrases: [spins to the left and falls down, twists to the left and collapses, turns left while falling to the ground, spins and drops to the floor on the left]
fall spin right:
  content: fall
  phrases: [spins to the right and falls down, twists to the right and collapses, turns right while falling to the ground, spins and drops to the floor on the right]
idle alert:
  content: idle
  phrases: [stands alert holding a sword and shield, waits in an alert stance, stands still and looks around alertly, stays on guard in place]
idle battle:
  content: idle
  phrases: [stands in a battle stance, waits in a fighting stance, holds a combat stance in place, stays ready to fight]
idle ready:
  content: idle
  phrases: [stands ready in place, waits in a ready stance, stands still and ready, holds a ready posture]
taunt pound chest:
  content: taunt
  phrases: [pounds the chest to taunt, beats on the chest with a fist, thumps the chest in a taunt, taunts by hitting the chest]
taunt roar:
  content: taunt
  phrases: [roars with the arms spread wide, throws the arms out and roars, taunts with a loud roar, spreads the arms and shouts]
taunt shield knock:
  content: taunt
  phrases: [knocks on a shield to taunt, bangs a sword against a shield, taunts by tapping the shield, strikes the own shield as a taunt]
turn left:
  content: turn-left
  phrases: [turns around to the left, turns to the left in place, pivots to the left, rotates to face the left]
turn right:
  content: turn-right
  phrases: [turns around to the right, turns to the right in place, pivots to the right, rotates to face the right]
walk backward:
  content: walk-back
  phrases: [walks backward, steps backward several times, walks backwards slowly, backs up step by step]
walk forward:
  content: walk
  phrases: [walks forward, walks straight ahead, takes steps forward, walks ahead]
walk left:
  content: walk-left
  phrases: [walks sideways to the left, steps to the left side, sidesteps toward the left, moves sideways to the left]
walk right:
  content: walk-right
  phrases: [walks sideways to the right, steps to the right side, sidesteps toward the right, moves sideways to the right]
run backward:
  content: run-back
  phrases: [runs backward, jogs backward, runs backwards quickly, moves backward at a run]
run forward:
  content: run
  phrases: [runs forward, jogs forward, runs straight ahead, runs ahead]
run left:
  content: run-left
  phrases: [runs to the left, runs while veering left, runs forward and curves to the left, runs off toward the left]
run right:
  content: run-right
  phrases: [runs to the right, runs while veering right, runs forward and curves to the right, runs off toward the right]
jog:
  content: run
  phrases: [jogs forward, jogs ahead at an easy pace, jogs in a straight line, runs slowly forward]
run:
  content: run
  phrases: [runs forward, runs straight ahead, runs ahead quickly, runs in a straight line]
walk:
  content: walk
  phrases: [walks forward, walks straight ahead, walks ahead at a steady pace, takes steps forward]
long walk:
  content: walk
  phrases: [walks forward for a while, walks a long way, keeps walking forward, walks along for some time]
stealthy walk:
  content: sneak
  phrases: [sneaks forward, walks stealthily, tiptoes forward quietly, creeps ahead carefully]
zombie walk:
  content: zombie-walk
  phrases: [walks like a zombie, shambles forward like a zombie, staggers ahead with stiff arms, lurches forward like the undead]
long zombie:
  content: zombie-walk
  phrases: [walks like a zombie for a while, shambles forward like a zombie, staggers along with stiff arms, lurches ahead like the undead]
ready to walk:
  content: walk
  phrases: [starts walking from a standstill, begins to walk forward, sets off walking, starts to walk ahead]
walk to ready:
  content: walk
  phrases: [walks and comes to a stop, walks forward and stops, slows down from walking to standing, walks a few steps and halts]
backflip:
  content: flip
  phrases: [does a backflip, flips backward, performs a back flip, jumps and flips over backward]
sideflip:
  content: flip
  phrases: [does a side flip, flips sideways in the air, performs a sideways flip, jumps and flips to the side]
cartwheel:
  content: cartwheel
  phrases: [does a cartwheel, performs a cartwheel, turns a cartwheel to the side, cartwheels across]
crawl:
  content: crawl
  phrases: [crawls forward on hands and knees, crawls along the floor, moves forward on all fours, crawls ahead]
dance a:
  content: dance-short
  phrases: [dances, performs a dance, dances in place, does a dance routine]
dance b:
  content: dance-short
  phrases: [dances energetically, performs a lively dance, dances with big arm movements, does a dance]
dance spin:
  content: dance-short
  phrases: [dances and spins around, spins in a dance, twirls while dancing, performs a spinning dance move]
getup facedown:
  content: getup
  phrases: [gets up from lying face down, rises from the ground after lying on the stomach, stands up from a prone position, pushes up off the floor and stands]
getup faceup:
  content: getup
  phrases: [gets up from lying on the back, rises from the ground after lying face up, stands up from lying down, sits up and gets to the feet]
jump:
  content: jump
  phrases: [jumps forward, leaps forward, does a long jump, jumps ahead with both feet]
roll:
  content: roll
  phrases: [rolls forward on the ground, does a forward roll, tumbles forward, rolls over and gets back up]
spin:
  content: spin
  phrases: [spins around in place, turns a full circle, pirouettes, twirls around]
kick:
  content: kick
  phrases: [kicks forward, kicks with one leg, throws a kick, kicks out with the foot]
spin kick:
  content: kick
  phrases: [does a spinning kick, spins and kicks, performs a roundhouse kick, kicks while turning around]
punch:
  content: punch
  phrases: [punches forward, throws a punch, punches with a fist, strikes with a punch]
punch forward:
  content: punch
  phrases: [punches straight forward, throws a straight punch, jabs forward with a fist, punches ahead]
punch left:
  content: punch
  phrases: [punches to the left, throws a punch to the left side, strikes to the left with a fist, punches leftward]
