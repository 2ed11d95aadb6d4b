<?xml version="1.0"?>
<Problem name="cleaning_robot_1599793130">
  <Robot robot="env30_q4_KPIECE1_problem/cleaner.urdf" scale="1.0">
    <Limits name="X" min="0.0" max="10.0" />
    <Limits name="Y" min="0.0" max="10.0" />
    <Limits name="Z" min="0.1" max="0.1" />
    <Home X="0.0" Y="0.0" Z="0.1" WX="0.0" WY="0.0" WZ="1.0" TH="0.0" />
  </Robot>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/wall_south.urdf" scale="1.0">
    <KauthamName name="wall_south" />
    <Home X="5.0" Y="-0.05" Z="0.3" WX="0.0" WY="0.0" WZ="1.0" TH="0.0" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/wall_north.urdf" scale="1.0">
    <KauthamName name="wall_north" />
    <Home X="5.0" Y="10.05" Z="0.3" WX="0.0" WY="0.0" WZ="1.0" TH="0.0" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/wall_west.urdf" scale="1.0">
    <KauthamName name="wall_west" />
    <Home X="-0.05" Y="5.0" Z="0.3" WX="0.0" WY="0.0" WZ="1.0" TH="0.0" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/wall_east.urdf" scale="1.0">
    <KauthamName name="wall_east" />
    <Home X="10.05" Y="5.0" Z="0.3" WX="0.0" WY="0.0" WZ="1.0" TH="0.0" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat0.urdf" scale="1.0">
    <KauthamName name="seat0" />
    <Home X="3.733750982017808" Y="6.894075259972853" Z="0.25" WX="0.0" WY="0.0" WZ="-1.0" TH="2.5825329501414536" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat1.urdf" scale="1.0">
    <KauthamName name="seat1" />
    <Home X="4.675145888989812" Y="5.649710631501518" Z="0.25" WX="0.0" WY="0.0" WZ="1.0" TH="0.5241931966794735" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat2.urdf" scale="1.0">
    <KauthamName name="seat2" />
    <Home X="3.7222711669561805" Y="5.380766035806628" Z="0.25" WX="0.0" WY="0.0" WZ="-1.0" TH="1.781061301551515" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat3.urdf" scale="1.0">
    <KauthamName name="seat3" />
    <Home X="2.9337850750502037" Y="5.536854744510807" Z="0.25" WX="0.0" WY="0.0" WZ="1.0" TH="0.2743836506601301" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat4.urdf" scale="1.0">
    <KauthamName name="seat4" />
    <Home X="6.1684251701807" Y="8.59637424722122" Z="0.25" WX="0.0" WY="0.0" WZ="-1.0" TH="0.9009822479923155" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat5.urdf" scale="1.0">
    <KauthamName name="seat5" />
    <Home X="8.585773549419155" Y="3.35243834911042" Z="0.25" WX="0.0" WY="0.0" WZ="1.0" TH="1.9385756786837707" />
    <Collision enabled="false" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat6.urdf" scale="1.0">
    <KauthamName name="seat6" />
    <Home X="8.963036894985539" Y="2.4218076056861975" Z="0.25" WX="0.0" WY="0.0" WZ="1.0" TH="1.9250035989438103" />
    <Collision enabled="false" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat7.urdf" scale="1.0">
    <KauthamName name="seat7" />
    <Home X="4.6248689436483605" Y="8.291127015314277" Z="0.25" WX="0.0" WY="0.0" WZ="-1.0" TH="0.9281239384012316" />
    <Collision enabled="false" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat8.urdf" scale="1.0">
    <KauthamName name="seat8" />
    <Home X="3.0210314882144633" Y="1.0576280711557766" Z="0.25" WX="0.0" WY="0.0" WZ="1.0" TH="1.675939759551487" />
    <Collision enabled="false" />
  </Obstacle>
  <Obstacle obstacle="env30_q4_KPIECE1_problem/seat9.urdf" scale="1.0">
    <KauthamName name="seat9" />
    <Home X="8.553598002124463" Y="8.6814393797968" Z="0.25" WX="0.0" WY="0.0" WZ="1.0" TH="0.4896995046151442" />
    <Collision enabled="false" />
  </Obstacle>
  <Controls robot="controls/env30_q4_KPIECE1_problem_robot.cntr" />
  <Planner>
    <Parameters>
      <Name>omplRRTConnect</Name>
    </Parameters>
  </Planner>
</Problem>
