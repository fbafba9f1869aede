<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="3.0"
  modelName="QuarterCarTest"
  instantiationToken="{6c0b8f4e-7a61-4d0f-9a55-1f1e2c3d4b03}"
  description="Quarter car (Table I of Zhang, Winner and Li) written apart from the bench: absolute heights, RK4 with a fixed internal step, tire lift-off"
  generationTool="hand-written (suspension HIL bench tests)"
  variableNamingConvention="flat">

  <CoSimulation
    modelIdentifier="quarter_car_test"
    canHandleVariableCommunicationStepSize="true"
    fixedInternalStepSize="0.00025"
    canGetAndSetFMUState="false"
    canSerializeFMUState="false"/>

  <UnitDefinitions>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logStatusError" description="errors: a rejected step, a failed initialization"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>

  <ModelVariables>
    <Float64 name="time" valueReference="999" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="m_body" valueReference="0" causality="parameter" variability="fixed" unit="kg" start="380"/>
    <Float64 name="m_wheel" valueReference="1" causality="parameter" variability="fixed" unit="kg" start="31"/>
    <Float64 name="c_body" valueReference="2" causality="parameter" variability="fixed" unit="N/m" start="29000"/>
    <Float64 name="c_tire" valueReference="3" causality="parameter" variability="fixed" unit="N/m" start="228000"/>
    <Float64 name="k_tire" valueReference="4" causality="parameter" variability="fixed" unit="N.s/m" start="400"/>
    <Float64 name="k_hard" valueReference="5" causality="parameter" variability="fixed" description="damper at 0 A" unit="N.s/m" start="6000"/>
    <Float64 name="k_soft" valueReference="6" causality="parameter" variability="fixed" description="damper at i_soft" unit="N.s/m" start="1500"/>
    <Float64 name="i_soft" valueReference="7" causality="parameter" variability="fixed" unit="A" start="1.6"/>
    <Float64 name="gravity" valueReference="8" causality="parameter" variability="fixed" unit="m/s2" start="9.81"/>
    <Float64 name="h_internal" valueReference="9" causality="parameter" variability="fixed" description="RK4 step; a communication step must be a multiple of it" unit="s" start="0.00025"/>
    <Float64 name="fail_at" valueReference="10" causality="parameter" variability="fixed" description="a step passing this time fails (negative: never); for tests" unit="s" start="-1"/>
    <Float64 name="damper_current" valueReference="20" causality="input" variability="continuous" unit="A" start="0"/>
    <Float64 name="road_z" valueReference="21" causality="input" variability="continuous" description="road height, up positive" unit="m" start="0"/>
    <Float64 name="road_v" valueReference="22" causality="input" variability="continuous" description="road vertical velocity" unit="m/s" start="0"/>
    <Float64 name="a_body" valueReference="30" causality="output" variability="continuous" unit="m/s2"/>
    <Float64 name="a_wheel" valueReference="31" causality="output" variability="continuous" unit="m/s2"/>
    <Float64 name="F_tire" valueReference="32" causality="output" variability="continuous" description="wheel load, static load included, >= 0" unit="N"/>
    <Float64 name="travel" valueReference="33" causality="output" variability="continuous" description="spring travel from static, > 0 rebound" unit="m"/>
    <Float64 name="v_body" valueReference="34" causality="output" variability="continuous" unit="m/s"/>
    <Float64 name="v_wheel" valueReference="35" causality="output" variability="continuous" unit="m/s"/>
    <Float64 name="v_rel" valueReference="36" causality="output" variability="continuous" description="v_body - v_wheel, > 0 rebound" unit="m/s"/>
    <Float64 name="F_dyn" valueReference="37" causality="output" variability="continuous" description="wheel load minus the static load" unit="N"/>
    <Float64 name="travel_mm" valueReference="38" causality="output" variability="continuous" description="spring travel, > 0 in compression" unit="mm"/>
    <Boolean name="lifted_off" valueReference="40" causality="output" variability="discrete" description="the tire carries no load"/>
  </ModelVariables>

  <ModelStructure>
    <Output valueReference="30"/>
    <Output valueReference="31"/>
    <Output valueReference="32"/>
    <Output valueReference="33"/>
    <Output valueReference="34"/>
    <Output valueReference="35"/>
    <Output valueReference="36"/>
    <Output valueReference="37"/>
    <Output valueReference="38"/>
    <Output valueReference="40"/>
    <InitialUnknown valueReference="30"/>
    <InitialUnknown valueReference="31"/>
    <InitialUnknown valueReference="32"/>
    <InitialUnknown valueReference="33"/>
    <InitialUnknown valueReference="34"/>
    <InitialUnknown valueReference="35"/>
    <InitialUnknown valueReference="36"/>
    <InitialUnknown valueReference="37"/>
    <InitialUnknown valueReference="38"/>
    <InitialUnknown valueReference="40"/>
  </ModelStructure>
</fmiModelDescription>
